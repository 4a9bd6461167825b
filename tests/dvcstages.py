"""The DVC stages of the study and its experiments, read once for the tests that check their deps
and params (tests/test_dvc_deps.py, tests/test_dvc_params.py)."""
from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Stage:
    name: str              # "<dvc.yaml path>:<stage>"
    wdir: Path             # where its paths are relative to
    commands: tuple        # each `python -m MODULE ARGS` command as (MODULE, [ARGS]), ${...} as "X"
    deps: tuple            # as written (${...} left in)
    params: tuple          # the params.yaml keys it lists (both of DVC's spellings)


def _listed_params(stage: dict) -> tuple:
    listed = set()
    for p in stage.get("params", []):
        if isinstance(p, dict):                    # {params.yaml: [keys]} (the experiments)
            for keys in p.values():
                listed |= set(keys)
        else:
            listed.add(p)
    return tuple(sorted(listed))


def read_stages() -> list[Stage]:
    out = []
    for dvc in [ROOT / "dvc.yaml", *sorted(ROOT.glob("experiments/*/dvc.yaml"))]:
        for name, stage in yaml.safe_load(dvc.read_text())["stages"].items():
            cmds = stage["cmd"] if isinstance(stage["cmd"], list) else [stage["cmd"]]
            commands = []
            for cmd in cmds:
                argv = shlex.split(re.sub(r"\$\{[^}]*\}", "X", cmd))
                if argv[:2] == ["python", "-m"]:
                    commands.append((argv[2], argv[3:]))
            wdir = (dvc.parent / stage.get("wdir", ".")).resolve()
            out.append(Stage(f"{dvc.relative_to(ROOT)}:{name}", wdir, tuple(commands),
                             tuple(stage.get("deps", [])), _listed_params(stage)))
    return out
