"""Config validation (one-line errors naming the key), params.yaml = composition of conf/, and the
Hydra app: a plain run, a multirun sweep with the joblib launcher, and submitit's local executor."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.config import ConfigError, load_config
from tests.simdata import compose_raw

ROOT = Path(__file__).resolve().parents[1]


def test_default_configs_of_every_rig_validate():
    for rig in ("basketball", "panoptic", "mvor"):
        cfg = load_config(compose_raw(f"rig={rig}"))
        assert cfg.rig.name == rig and len(cfg.rig.nodes) >= 3
    assert load_config(compose_raw("rig=panoptic")).lidar.model == "mid40"
    assert load_config(compose_raw("rig=panoptic", "lidar=multiline")).lidar.model == "multiline"


@pytest.mark.parametrize("overrides, key", [
    (["+rig.colour=red"], "rig.colour: unknown key"),
    (["lidar.fov_deg=-10"], "lidar.fov_deg"),
    (["rig.num_people=0"], "rig.num_people: must be at least 1"),
    (["rig.nodes.0.position=[0.0,-9.0,-0.5]"], "rig.nodes[0].position"),
    (["rig.nodes.1.target=[16.0,40.0,1.5]"], "rig.nodes[1].target: camera node1 does not see the scene"),
    (["frames=0"], "frames: must be at least 1"),
    (["raycaster=optix"], "raycaster: unknown backend"),
    (["lidar.model=velodyne"], "lidar.model: unknown model"),
    (["render.scale=0"], "render.scale"),
    (["+motion.action_weights.moonwalk=1.0"], "motion.action_weights"),
    (["rig.nodes.0.position=[1,2]"], "rig.nodes[0].position"),
    (["labels.det2d_swap_prob=1.5"], "labels.det2d_swap_prob"),
    (["seed=abc"], "seed: expected an integer"),
])
def test_invalid_config_names_key_in_one_line(overrides, key):
    with pytest.raises(ConfigError) as e:
        load_config(compose_raw(*overrides))
    msg = str(e.value)
    assert key in msg, msg
    assert "\n" not in msg


def test_cli_invalid_config_exits_with_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sim", "rig.num_people=0", f"out={tmp_path}/x",
                        f"hydra.run.dir={tmp_path}/h"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2
    lines = [l for l in r.stderr.strip().splitlines() if l.strip()]
    assert lines == ["config error: rig.num_people: must be at least 1, got 0"], r.stderr
    assert not (tmp_path / "x").exists(), "nothing is written before validation passes"


def test_params_yaml_is_the_composition_of_conf():
    from sim.params import compose_params

    assert (ROOT / "params.yaml").read_text() == compose_params(), \
        "params.yaml is stale: run `python -m sim.params`"


SWEEP = ["rig.num_people=1", "frames=1", "render=none", "lidar.integration_s=0.02", "output.progress=false"]


def _run_sim(args, tmp_path, timeout=600):
    env = dict(os.environ, PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "egl"))
    r = subprocess.run([sys.executable, "-m", "sim", *args, *SWEEP, f"hydra.sweep.dir={tmp_path}/multirun",
                        f"hydra.run.dir={tmp_path}/run"], capture_output=True, text=True, cwd=ROOT,
                       timeout=timeout, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    return r


def test_multirun_sweep_over_rigs_with_joblib_launcher(tmp_path):
    from sim.dataset import SimDataset

    _run_sim(["-m", "rig=basketball,panoptic", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
              f"out={tmp_path}/data/${{rig.name}}"], tmp_path)
    bb, pa = SimDataset(tmp_path / "data/basketball"), SimDataset(tmp_path / "data/panoptic")
    assert bb.num_views == 4 and pa.num_views == 5
    assert len(bb.frame(0).points) > 1000 and len(pa.frame(0).points) > 1000


def test_sweep_over_a_key_out_does_not_name_gives_each_job_its_own_folder(tmp_path):
    """`-m output.shard_frames=1,2` used to send both jobs to one folder (the second refused it;
    in parallel both wrote into it): each job now writes `<out>_<key>-<value>`, said in one line;
    with an explicit out= naming no swept key the sweep stops before any job runs."""
    from sim.dataset import SimDataset

    r = _run_sim(["-m", "output.shard_frames=1,2", f"paths.sim={tmp_path}/data"], tmp_path)
    assert f"each writes its own folder instead ({tmp_path}/data/basketball_s0_output.shard_frames-1" in r.stderr
    one, two = (SimDataset(tmp_path / f"data/basketball_s0_output.shard_frames-{k}") for k in (1, 2))
    assert one.meta["shard_frames"] == 1 and two.meta["shard_frames"] == 2
    assert not (tmp_path / "data/basketball_s0").exists()
    env = dict(os.environ, PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "egl"))
    r = subprocess.run([sys.executable, "-m", "sim", "-m", "output.shard_frames=1,2", *SWEEP,
                        f"out={tmp_path}/mine", f"hydra.sweep.dir={tmp_path}/multirun"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120, env=env)
    assert r.returncode == 2 and not (tmp_path / "mine").exists()
    assert r.stderr.strip() == (f"config error: out: the sweep's jobs output.shard_frames=1 and output.shard_frames=2 "
                                f"would both write {tmp_path}/mine; put the swept keys in out (e.g. "
                                f"out='{tmp_path}/mine_${{output.shard_frames}}') or drop out="), r.stderr


def test_sweep_folder_names_are_distinct_for_any_values(capsys):
    """Values that differ only in a sign or in characters a folder name cannot hold still get
    their own folders; rigs that share a name are told apart by the rig key (composed only, no
    simulation)."""
    import pytest

    from sim.app import _suffix, separate_sweep_outputs

    assert _suffix({"a": "-1"}, ["a"]) != _suffix({"a": "1"}, ["a"])
    assert len({_suffix({"a": v}, ["a"]) for v in ("a b", "a-b", "a/b", "a_b")}) == 4
    assert separate_sweep_outputs(["-m", "lidar.seed_offset=-1,1"]) == \
        ["out='${paths.sim}/${rig.name}_s${seed}_${sim_sweep_name:lidar.seed_offset}'"]
    assert "basketball_s0_lidar.seed_offset--1, data/sim/basketball_s0_lidar.seed_offset-1)" in capsys.readouterr().err
    assert separate_sweep_outputs(["-m", "rig=single,pair", "rig.name=x"]) == \
        ["out='${paths.sim}/${rig.name}_s${seed}_${sim_sweep_name:rig}'"]
    assert "(data/sim/x_s0_rig-single, data/sim/x_s0_rig-pair)" in capsys.readouterr().err
    # a sweep whose jobs already have their own folders is left as it is
    assert separate_sweep_outputs(["-m", "rig=single,pair", "seed=1,2"]) == []
    with pytest.raises(SystemExit):
        separate_sweep_outputs(["-m", "frames=1,2", "seed=0,1", "out=/x/o_${seed}"])
    assert "(e.g. out='/x/o_${seed}_${frames}')" in capsys.readouterr().err


def test_a_sweep_with_one_bad_job_stops_before_any_job_runs(tmp_path, capsys):
    """`-m frames=2,abc` wrote the frames=2 dataset before failing on abc: every job's config is
    now validated first (composed only, no simulation)."""
    import pytest

    from sim.app import check_sweep_jobs

    with pytest.raises(SystemExit) as e:
        check_sweep_jobs(["-m", "frames=2,abc", "seed=0,1", f"out={tmp_path}/o_${{frames}}_${{seed}}"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("config error: sweep job frames=abc: frames: ")
    assert err.endswith("(no job was run)") and "\n" not in err
    check_sweep_jobs(["-m", "frames=2,3", "seed=0,1"])           # good jobs pass silently
    assert capsys.readouterr().err == ""
    with pytest.raises(SystemExit):                              # a bad key no job sweeps: every job's
        check_sweep_jobs(["-m", "frames=2,3", "rig.num_people=-1"])
    assert capsys.readouterr().err.startswith("config error: every sweep job: rig.num_people")
    env = dict(os.environ, PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "egl"))
    r = subprocess.run([sys.executable, "-m", "sim", "-m", "frames=1,abc", *SWEEP[:1], *SWEEP[2:],
                        f"out={tmp_path}/o_${{frames}}"], capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
    assert r.returncode == 2 and "sweep job frames=abc" in r.stderr, r.stderr[-2000:]
    assert not list(tmp_path.iterdir())                          # the good job did not run either


def test_submitit_local_executor(tmp_path):
    from sim.dataset import SimDataset

    _run_sim(["-m", "seed=3", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10",
              f"out={tmp_path}/data/s${{seed}}"], tmp_path)
    ds = SimDataset(tmp_path / "data/s3")
    assert ds.meta["seed"] == 3 and np.isfinite(ds.frame(0).points).all()


def test_cli_unknown_override_key_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sim", "rig.colour=red", f"hydra.run.dir={tmp_path}/h"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2
    lines = [l for l in r.stderr.strip().splitlines() if l.strip()]
    assert len(lines) == 1 and "rig.colour" in lines[0], r.stderr


def test_simulate_stage_splits_set_seed_frames_output_and_may_drop_images():
    import pytest
    import yaml

    from sim.config import ConfigError, load_config
    from sim.params import compose_params
    from sim.stage import split_params
    params = {"seed": 0, "frames": 20, "out": "x", "render": {"enabled": True, "scale": 1.0}}
    cfg = split_params(params, "train_01", {"seed": 1, "frames": 60, "images": False}, "data/sim")
    assert (cfg["seed"], cfg["frames"], cfg["out"]) == (1, 60, "data/sim/train_01")
    assert cfg["render"] == {"enabled": False, "scale": 1.0} and params["render"]["enabled"] is True
    assert split_params(params, "train", {"seed": 0, "frames": 60}, "d")["render"]["enabled"] is True
    full = yaml.safe_load(compose_params([]))
    assert load_config(split_params(full, "train_01", full["splits"]["train_01"], "d")).render.enabled is False
    full["splits"]["train"]["image"] = False
    with pytest.raises(ConfigError, match="splits.train.image: unknown key"):
        load_config(full)


def test_default_study_simulates_lidar_only_detector_sequences():
    import yaml

    from sim.params import compose_params
    splits = yaml.safe_load(compose_params([]))["splits"]
    extra = [k for k in splits if k not in ("train", "test")]
    assert extra and all(splits[k].get("images") is False for k in extra)
    seeds = [s["seed"] for s in splits.values()]
    assert len(set(seeds)) == len(seeds)                  # no sequence repeats another


def test_study_target_rig_moves_every_target_split_and_only_those():
    """`dvc exp run -S study.target_rig=NAME` (the same composition): the study's target splits all
    simulate NAME, the source splits keep the basketball rig; an unknown rig is one line."""
    import subprocess
    import sys

    import yaml

    from sim.params import compose_params
    default = yaml.safe_load(compose_params([]))["splits"]
    moved = yaml.safe_load(compose_params(["study.target_rig=heterogeneous"]))
    assert moved["study"] == {"target_rig": "heterogeneous"}
    targets = [k for k in default if k.startswith("target_")]
    assert len(targets) == 8 and all(default[k]["rig"] == "panoptic" for k in targets)
    for name, split in moved["splits"].items():
        assert split == ({**default[name], "rig": "heterogeneous"} if name in targets else default[name]), name
    r = subprocess.run([sys.executable, "-m", "sim.params", "--out", "/dev/null", "rig=nosuch"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()] and "Could not find 'rig/nosuch'" in r.stderr
