"""Splits that set anything: a group by option name (rig: panoptic brings its Mid-40s), a mapping
merged into a section, num_people, dotted keys in `set`; every split validated before any is
written."""
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sim.config import ConfigError, load_config
from sim.params import compose_params
from sim.stage import split_configs, split_params

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def params():
    return yaml.safe_load(compose_params([]))


def test_split_selects_another_rig_with_its_own_lidar(params):
    cfg = load_config(split_params(params, "cross", {"seed": 2000, "frames": 5, "rig": "panoptic"}, "d"))
    assert cfg.rig.name == "panoptic" and len(cfg.rig.nodes) == 5 and cfg.lidar.model == "mid40"
    assert (cfg.seed, cfg.frames, cfg.out) == (2000, 5, "d/cross")
    assert cfg.render.scale == params["render"]["scale"]          # untouched sections stay
    base = load_config(split_params(params, "train", params["splits"]["train"], "d"))
    assert base.rig.name == "basketball" and base.lidar.model == "mid100"


def test_split_mappings_num_people_and_dotted_keys(params):
    split = {"seed": 3, "frames": 2, "render": {"scale": 0.5}, "num_people": 2, "lidar": "multiline",
             "set": {"rig.nodes.0.lidar": "mid40", "lidar.noise.range_sigma_m": 0.03,
                     "labels.det2d_sigma_px": 1.0}}
    cfg = load_config(split_params(params, "x", split, "d"))
    from sim.rigs import build_lidars

    assert cfg.render.scale == 0.5 and cfg.rig.num_people == 2 and cfg.labels.det2d_sigma_px == 1.0
    assert [l.model_config.model for l in build_lidars(cfg.rig, cfg.lidar)] == ["mid40"] + ["multiline"] * 3
    assert cfg.lidar.noise.range_sigma_m == 0.03 and params["lidar"]["model"] == "mid100"


def test_random_rig_splits_draw_a_rig_each(params):
    a = load_config(split_params(params, "a", {"seed": 10, "frames": 1, "rig": "random"}, "d"))
    b = load_config(split_params(params, "b", {"seed": 11, "frames": 1, "rig": "random"}, "d"))
    assert a.rig.name == b.rig.name == "random"
    assert [n.position for n in a.rig.nodes] != [n.position for n in b.rig.nodes]


@pytest.mark.parametrize("split, key", [
    ({"rig": "stadium"}, "splits.bad.rig: unknown rig option 'stadium'"),
    ({"lidar": "hdl64"}, "splits.bad.lidar: unknown lidar option"),
    ({"set": {"rig.nodes.9.lidar": "mid40"}}, "splits.bad.set.rig.nodes.9.lidar: index 9 is out of range"),
    ({"set": {"rig.colour": "red"}}, "splits.bad: rig.colour: unknown key"),
    ({"set": {"rig.nodes.0.lidar.model": "hdl64"}}, "splits.bad: rig.nodes[0].lidar.model: unknown model 'hdl64'"),
    ({"num_people": 0}, "splits.bad.num_people: must be at least 1"),
    ({"rig": "panoptic", "set": {"rig.nodes.1.target": [40.0, 40.0, 0.9]}}, "splits.bad: rig.nodes[1].target: camera node1 does not see"),
])
def test_bad_split_is_refused_naming_split_and_key(params, split, key):
    params = {**params, "splits": {"train": {"seed": 0, "frames": 2}, "bad": {"seed": 5, "frames": 2, **split}}}
    with pytest.raises(ConfigError) as e:
        split_configs(params, "d")
    assert key in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_stage_writes_a_second_rig_as_a_split_and_validates_all_first(tmp_path, params):
    tiny = {"frames": 1, "images": False, "num_people": 1, "set": {"lidar.integration_s": 0.02}}
    params = {**params, "output": {**params["output"], "progress": False},
              "splits": {"src": {"seed": 0, **tiny}, "tgt": {"seed": 1, "rig": "panoptic", **tiny}}}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({**params, "splits": {**params["splits"],
                                                         "late": {"seed": 2, "frames": 1, "rig": "stadium"}}}))
    run = [sys.executable, "-m", "sim.stage", "--params", str(path), "--out-root", str(tmp_path / "data")]
    r = subprocess.run(run, capture_output=True, text=True, cwd=ROOT, timeout=300)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "splits.late.rig" in lines[0], r.stderr
    assert not (tmp_path / "data").exists(), "a bad last split stops the stage before the first is written"
    path.write_text(yaml.safe_dump(params))
    r = subprocess.run(run, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    from sim.dataset import SimDataset

    src, tgt = SimDataset(tmp_path / "data/src"), SimDataset(tmp_path / "data/tgt")
    assert (src.num_views, tgt.num_views) == (4, 5)
    assert {l.model["model"] for l in tgt.rig.lidars} == {"mid40"}


def test_stage_workers_write_the_same_bytes_and_a_bad_count_is_one_line(tmp_path, params):
    """--workers N (the study passes auto): shard processes kept warm over the splits; the data
    are those of one process, byte for byte."""
    import hashlib

    tiny = {"frames": 2, "images": False, "num_people": 1, "set": {"lidar.integration_s": 0.02}}
    params = {**params, "output": {**params["output"], "progress": False, "shard_frames": 1},
              "splits": {"src": {"seed": 0, **tiny}, "tgt": {"seed": 1, "rig": "panoptic", **tiny}}}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params))

    def digest(root):
        return {str(p.relative_to(root)): hashlib.md5(p.read_bytes()).hexdigest()
                for p in sorted(root.rglob("*.parquet"))}

    outs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        r = subprocess.run([sys.executable, "-m", "sim.stage", "--params", str(path), "--out-root", str(out),
                            "--workers", workers], capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        outs[workers] = digest(out)
    assert len(outs["1"]) >= 2 * 2 * 3 and outs["1"] == outs["2"]
    r = subprocess.run([sys.executable, "-m", "sim.stage", "--params", str(path), "--out-root", str(tmp_path / "x"),
                        "--workers", "none"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "--workers none" in lines[0], r.stderr
