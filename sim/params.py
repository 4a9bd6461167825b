"""Write the generated defaults in conf/defaults/ and params.yaml, the composition of conf/ (exactly
what `dvc exp run` writes with Hydra enabled), so plain `dvc repro` and `dvc exp run -S ...` see
the same parameters.

    python -m sim.params            # rewrite conf/defaults/*.yaml and params.yaml
    python -m sim.params --check    # exit 1 if any of them is out of date
    python -m sim.params --out params_pose_long.yaml +experiment=pose_long   # a composed variant

Defaults are written once: in the dataclass of each section (with the comment that says why).
conf/defaults/<file>.yaml is generated from it (DEFAULTS below) and comes first in the defaults
list of conf/config.yaml, so the conf/ sections and group options hold only the study's choices,
and params.yaml (and `dvc exp run`'s own Hydra composition) still holds every key. The schemas are
named by module path and imported only while generating: importing sim never loads pipeline/.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from sim.atomic import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]

DEFAULTS_DIR = ROOT / "conf" / "defaults"

# conf/defaults/<file>.yaml: (Hydra package = the section's dotted key, the schema that holds its
# defaults). A section of a new schema: add a line here and its entry to conf/config.yaml's
# defaults list (before the group or section that sets its choices).
DEFAULTS = {
    "detect": ("detect", "pipeline.detect.config:DetectorConfig"),
    "pose": ("pose", "pipeline.pose.stage:PoseStageConfig"),
    "pose_adapt": ("pose.adapt", "pipeline.adapt.stage:AdaptStageConfig"),
    "avatars": ("avatars", "sim.avatars:AvatarConfig"),
    "motion": ("motion", "sim.motion.clip:MotionConfig"),
    "render": ("render", "sim.render:RenderConfig"),
    "labels": ("labels", "sim.config:LabelConfig"),
    "output": ("output", "sim.config:OutputConfig"),
}


def _schema(ref: str) -> type:
    import importlib

    module, name = ref.split(":")
    return getattr(importlib.import_module(module), name)


def _field_comments(cls) -> dict[str, tuple[list[str], list[str]]]:
    """Per field of `cls`: (the comment lines just above it, its trailing comment and the comment
    lines continuing it), read from the class's source, so the generated YAML says why."""
    import ast
    import inspect
    import io
    import textwrap
    import tokenize

    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    lines = source.splitlines()
    comments = {tok.start[0]: (tok.start[1], tok.string.lstrip("#").strip())
                for tok in tokenize.generate_tokens(io.StringIO(source).readline)
                if tok.type == tokenize.COMMENT}
    body = ast.parse(source).body[0].body
    out = {}
    prev_end = body[0].lineno - 1 if body else 0
    for node in body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            indent = node.col_offset
            above = []
            for ln in range(prev_end + 1, node.lineno):
                col_text = comments.get(ln)
                if col_text and lines[ln - 1].strip().startswith("#") and col_text[0] == indent:
                    above.append(col_text[1])
                elif not lines[ln - 1].strip():
                    above = []
            trailing = [comments[ln][1] for ln in range(node.lineno, node.end_lineno + 1) if ln in comments]
            ln = node.end_lineno + 1
            while ln <= len(lines) and ln in comments and lines[ln - 1].strip().startswith("#") \
                    and comments[ln][0] > indent:
                trailing.append(comments[ln][1])
                ln += 1
            out[node.target.id] = ([c for c in above if c], [c for c in trailing if c])
            prev_end = ln - 1
        else:
            prev_end = node.end_lineno
    return out


def _yaml_value(value) -> str:
    import yaml

    from sim.typed_config import to_plain

    text = yaml.safe_dump(to_plain(value), default_flow_style=True, width=10**6, sort_keys=False)
    return text.removesuffix("\n...\n").strip()


def _dataclass_yaml(obj, indent: int = 0) -> list[str]:
    import dataclasses

    pad = " " * indent
    notes = _field_comments(type(obj))
    out = []
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        above, trailing = notes.get(f.name, ([], []))
        out += [f"{pad}# {c}" for c in above]
        value = getattr(obj, f.name)
        head = f"{pad}{f.name}:" + ("" if dataclasses.is_dataclass(value) else f" {_yaml_value(value)}")
        if trailing:
            column = max(len(head) + 2, 40)
            out.append(f"{head.ljust(column)}# {trailing[0]}")
            out += [f"{' ' * column}# {c}" for c in trailing[1:]]
        else:
            out.append(head)
        if dataclasses.is_dataclass(value):
            out += _dataclass_yaml(value, indent + 2)
    return out


def defaults_yaml(package: str, ref: str) -> str:
    """The text of one generated defaults file: every field of schema `ref` at its default."""
    module, name = ref.split(":")
    lines = [f"# @package {package}",
             f"# GENERATED by `python -m sim.params` from {module}.{name}: do not edit.",
             f"# Every default of `{package}` is written once, in that dataclass (a new key: add it there and",
             "# rerun `python -m sim.params`); conf/ sets only the study's choices over these."]
    return "\n".join(lines + _dataclass_yaml(_schema(ref)())) + "\n"


def generated_defaults() -> dict[Path, str]:
    return {DEFAULTS_DIR / f"{stem}.yaml": defaults_yaml(package, ref) for stem, (package, ref) in DEFAULTS.items()}



def compose_params(overrides=()) -> str:
    """params.yaml's text: conf/ composed with `overrides` and resolved, as `dvc exp run` writes it.
    A malformed file under conf/, an unknown option or a bad override is a ConfigError (one line)."""
    import yaml
    from dvc.utils.hydra import compose_and_dump
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from sim.config import ConfigError
    from sim.errors import one_line

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "params.yaml"
        try:
            compose_and_dump(out, str(ROOT / "conf"), None, "config", str(ROOT / ".dvc"), list(overrides))
        except (yaml.YAMLError, HydraException, OmegaConfBaseException) as e:
            raise ConfigError(f"composing conf/ with {list(overrides)}: {one_line(e)}") from None
        return out.read_text()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if conf/defaults/ or the params file is out of date (writes nothing)")
    ap.add_argument("--out", default=None, help="file to write (default: the committed params.yaml)")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. +experiment=pose_long")
    args = ap.parse_args(argv)
    from sim.config import ConfigError, check_group_overrides

    target = Path(args.out) if args.out else ROOT / "params.yaml"
    defaults = generated_defaults()
    orphans = sorted(set(DEFAULTS_DIR.glob("*.yaml")) - set(defaults))   # a schema no longer listed
    try:
        check_group_overrides(args.overrides)
        if args.check:
            stale = [p for p, text in defaults.items() if not p.exists() or p.read_text() != text] + orphans
            if stale:
                names = ", ".join(str(p.relative_to(ROOT)) for p in stale)
                print(f"{names}: out of date with the dataclass defaults; run: python -m sim.params", file=sys.stderr)
                sys.exit(1)
            if not target.exists() or target.read_text() != compose_params(args.overrides):
                print(f"{target.name} differs from the composition of conf/; run: python -m sim.params", file=sys.stderr)
                sys.exit(1)
            return
        # the defaults first: the composition reads them
        DEFAULTS_DIR.mkdir(exist_ok=True)
        for path in orphans:
            path.unlink()
            print(f"removed {path.relative_to(ROOT)}")
        for path, text in defaults.items():
            if not path.exists() or path.read_text() != text:
                write_text_atomic(path, text)
                print(f"wrote {path.relative_to(ROOT)}")
        write_text_atomic(target, compose_params(args.overrides))
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
