"""Defaults are written once, in the dataclasses: conf/defaults/ is generated from them (python -m
sim.params), conf/ holds only the study's choices over them, params.yaml holds every key."""
from pathlib import Path

import pytest
import yaml

from sim import params as sim_params
from sim.typed_config import build_dataclass, to_plain

ROOT = Path(__file__).resolve().parents[1]
# option-identity keys: a group option names itself even where that is the default
IDENTITY = {"detect.method", "pose.model", "motion.source"}


def _leaves(d, pre=""):
    for k, v in d.items():
        key = f"{pre}.{k}" if pre else str(k)
        if isinstance(v, dict):
            yield from _leaves(v, key)
        else:
            yield key, v


def _section(data: dict, package: str):
    for part in package.split("."):
        data = data[part]
    return data


def _defaults() -> dict:
    """dotted key -> default, over every generated section."""
    out = {}
    for package, ref in sim_params.DEFAULTS.values():
        out.update({f"{package}.{k}": v for k, v in _leaves(to_plain(sim_params._schema(ref)()))})
    return out


def test_generated_defaults_are_up_to_date_and_listed_in_the_defaults_list():
    listed = yaml.safe_load((ROOT / "conf" / "config.yaml").read_text())["defaults"]
    for path, text in sim_params.generated_defaults().items():
        assert path.read_text() == text, f"{path.name} is stale: run python -m sim.params"
        assert f"defaults/{path.stem}" in listed


@pytest.mark.parametrize("stem", sorted(sim_params.DEFAULTS))
def test_generated_file_builds_exactly_the_dataclass_defaults(stem):
    package, ref = sim_params.DEFAULTS[stem]
    schema = sim_params._schema(ref)
    text = sim_params.defaults_yaml(package, ref)
    assert text.startswith(f"# @package {package}\n")
    built = build_dataclass(schema, yaml.safe_load(text), package)
    assert built == schema()
    # every field, nested ones included, and in the dataclass's order
    assert list(yaml.safe_load(text)) == [f for f in to_plain(schema())]


def test_generated_file_carries_the_dataclass_comments():
    text = sim_params.defaults_yaml("detect", sim_params.DEFAULTS["detect"][1])
    lines = text.splitlines()
    i = next(n for n, line in enumerate(lines) if line.startswith("density_features:"))
    assert "local maximum" in " ".join(lines[i - 3:i])              # the comment block above the field
    assert any(line.startswith("nms_iou: 0.1") and "# BEV IoU" in line for line in lines)   # trailing


def test_params_yaml_holds_every_key_of_the_generated_sections():
    data = yaml.safe_load((ROOT / "params.yaml").read_text())
    keys = {k for k, _ in _leaves(data)}
    missing = sorted(k for k in _defaults() if k not in keys)
    assert not missing, f"params.yaml lacks {missing}: run python -m sim.params"


def test_conf_sets_only_choices_over_the_defaults():
    defaults = _defaults()
    files = {"detector": "detect", "model": "pose", "render": "render", "avatars": "avatars",
             "motion": "motion", "labels": "labels", "output": "output"}
    found = []
    for group, package in files.items():
        for f in sorted((ROOT / "conf" / group).glob("*.yaml")):
            found += [(f.name, k, v) for k, v in _leaves(yaml.safe_load(f.read_text()) or {}, package)]
    config = yaml.safe_load((ROOT / "conf" / "config.yaml").read_text())
    found += [("config.yaml", k, v) for s in ("detect", "pose", "render") if s in config
              for k, v in _leaves(config[s], s)]
    same = [(f, k) for f, k, v in found if k in defaults and k not in IDENTITY and v == defaults[k]
            and type(v) is type(defaults[k])]
    assert not same, f"keys set in conf/ to their dataclass default (drop them): {same}"
    assert len(found) >= 10   # the study's choices are still there (detect.epochs, pose.tta_views, ...)


def test_a_group_option_composes_over_the_defaults():
    """render=none and detector=cluster set one key each; every other key keeps its default."""
    data = yaml.safe_load(sim_params.compose_params(["render=none", "detector=cluster"]))
    defaults = _defaults()
    assert data["render"]["enabled"] is False and data["render"]["scale"] == defaults["render.scale"]
    assert data["detect"]["method"] == "cluster"
    assert {f"detect.{k}" for k, _ in _leaves(data["detect"])} == {k for k in defaults if k.startswith("detect.")}


def test_check_names_a_stale_generated_file(monkeypatch, capsys):
    real = sim_params.generated_defaults()
    path = sim_params.DEFAULTS_DIR / "detect.yaml"
    monkeypatch.setattr(sim_params, "generated_defaults", lambda: {**real, path: real[path] + "new_key: 1\n"})
    with pytest.raises(SystemExit) as e:
        sim_params.main(["--check"])
    assert e.value.code == 1
    assert "conf/defaults/detect.yaml: out of date" in capsys.readouterr().err
    assert path.read_text() == real[path]   # --check writes nothing
