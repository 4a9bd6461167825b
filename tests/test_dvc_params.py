"""Every DVC stage lists, among its params, each params.yaml key that its configuration is read from.

A key a stage reads but does not list lets `dvc repro` call the stage up to date after that key
changed. Checked by mutation: each top-level key of params.yaml (and each key of `pose` and
`pose_runs`, which stages list piecemeal) that a stage does not list is removed from a copy of
params.yaml, then changed in every leaf, and the stage's own config loader must give the same
configuration (for the simulator: each split's data config and output folder) as before."""
from __future__ import annotations

import copy
import dataclasses
import functools
from pathlib import Path

import pytest
import yaml

from tests.dvcstages import ROOT, read_stages

PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
PIECEMEAL = ("pose", "pose_runs")          # sections whose keys some stages list one by one


def _arg(argv, flag, default=None):
    return argv[argv.index(flag) + 1] if flag in argv else default


def _plain(x, params_path):
    """Nested plain data of a loaded configuration, the params file's own path left out."""
    if dataclasses.is_dataclass(x):
        return _plain(dataclasses.asdict(x), params_path)
    if isinstance(x, dict):
        return {k: _plain(v, params_path) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v, params_path) for v in x]
    x = x if isinstance(x, (str, int, float, bool, type(None))) else str(x)
    return "PARAMS" if x == str(params_path) else x


def _load(module: str, argv: list, params_path: Path):
    """The configuration the stage's command reads from `params_path`, by its own loader."""
    run = _arg(argv, "--run")
    if module == "pipeline.pose.stage":
        from pipeline.pose.stage import load_stage_config
        return load_stage_config(params_path, run)
    if module in ("pipeline.adapt.stage", "pipeline.adapt.ablation"):
        from pipeline.adapt.stage import load_configs
        return load_configs(params_path, run)
    if module in ("pipeline.detect.stage", "pipeline.detect.rigs"):
        from pipeline.detect.stage import load_params
        return load_params(params_path)
    if module == "sim.stage":
        from sim.generate import data_config
        from sim.stage import split_configs

        # what each split's data depends on (meta.json's config), and where it goes
        return [(c.out, data_config(c)) for c in split_configs(
            yaml.safe_load(params_path.read_text()), _arg(argv, "--out-root", "data/sim"),
            _arg(argv, "--section", "splits"))]
    if module == "pipeline.report":
        from pipeline.report.inputs import resolve_inputs
        return resolve_inputs(params_path)
    raise AssertionError(f"no loader known for {module}: add it here")


STAGES = [(s.name, module, argv, s.params) for s in read_stages() for module, argv in s.commands]


def _candidates(listed, data=PARAMS, prefix=""):
    """The keys to mutate: every key the stage does not list, as high up as it can be taken whole
    (a section some of whose keys are listed is taken key by key), and each key of the piecemeal
    sections, which stages list one by one."""
    out = []
    for key, value in data.items():
        name = prefix + str(key)
        if name in listed:
            continue
        partly = any(l.startswith(name + ".") for l in listed)
        if isinstance(value, dict) and (partly or name in PIECEMEAL):
            out += _candidates(listed, value, name + ".")
        if not partly:
            out.append(name)
    return out


def _perturbed(value):
    """Every leaf of `value` changed (a number moved, a flag flipped, a string extended)."""
    if isinstance(value, dict):
        return {k: _perturbed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_perturbed(v) for v in value]
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        return value + 1
    if isinstance(value, str):
        return value + "_x"
    return value


def _mutations(key):
    """params.yaml without `key`, and with every leaf under `key` changed (a key whose value is
    its default is missed by the first, a key read only when present by the second)."""
    for how in ("removed", "changed"):
        data = copy.deepcopy(PARAMS)
        parts = key.split(".")
        node = data
        for p in parts[:-1]:
            node = node[p]
        if how == "removed":
            del node[parts[-1]]
        else:
            node[parts[-1]] = _perturbed(node[parts[-1]])
        yield how, data


@pytest.fixture(autouse=True)
def _compose_once(monkeypatch):
    """Hydra's composition of conf/ for a split depends on the split's group choices only."""
    import sim.stage

    cached = functools.lru_cache(maxsize=None)(sim.stage._compose_sections)
    monkeypatch.setattr(sim.stage, "_compose_sections", lambda o: copy.deepcopy(cached(tuple(o))))


@pytest.mark.parametrize("stage, module, argv, listed", STAGES, ids=[s[0] for s in STAGES])
def test_stage_params_cover_what_its_loader_reads(stage, module, argv, listed, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    if module == "pipeline.report":
        # under dvc repro the report's test splits are deps, so they exist and it names their rigs
        # from their meta.json; only before they are simulated (a fresh clone) does it compose them
        # from params.yaml's splits, which no run of the stage does
        import pipeline.report.scenes

        monkeypatch.setattr(pipeline.report.scenes, "rig_name",
                            lambda data_dir, params, fallback: str(data_dir))
    base = _plain(_load(module, argv, ROOT / "params.yaml"), ROOT / "params.yaml")
    unlisted = []
    path = tmp_path / "params.yaml"
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    for key in _candidates(listed):
        for how, data in _mutations(key):
            path.write_text(yaml.dump(data, Dumper=dumper, sort_keys=False))
            try:
                got = _plain(_load(module, argv, path), path)
            except Exception as e:                 # noqa: BLE001 - an error too says the key is read
                got = f"error: {e}"
            if got != base:
                unlisted.append(f"{key} ({how})")
                break
    assert not unlisted, f"{stage}: reads params it does not list: {unlisted}"
