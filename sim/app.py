"""Hydra entry point: `python -m sim [overrides]`, e.g.

    python -m sim rig=basketball frames=20 out=data/sim/court
    python -m sim -m rig=basketball,panoptic                     # a sweep, one dataset per rig
    python -m sim -m rig=basketball,panoptic hydra/launcher=joblib  # jobs in parallel on local cores
    python -m sim -m seed=0,1,2 hydra/launcher=slurm               # on a Slurm cluster (submitit)
"""
from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")


def compose_config(overrides=()):
    """The validated SimConfig of conf/config.yaml with Hydra overrides (outside a Hydra run)."""
    from hydra import compose, initialize_config_dir

    from sim.config import load_config

    with initialize_config_dir(CONF_DIR, version_base="1.3"):
        return load_config(compose("config", overrides=list(overrides)))


def run(cfg) -> Path:
    """Validate, then generate. Known problems (a config key, the output folder, a missing input
    file) exit with one line on stderr (status 2) and nothing written; anything else is a bug and
    keeps its traceback."""
    from sim.config import ConfigError, load_config
    from sim.errors import UserError, one_line
    from sim.generate import generate_dataset

    try:
        sim_cfg = load_config(cfg)
        out = generate_dataset(sim_cfg)
    except ConfigError as e:
        print(f"config error: {one_line(e)}", file=sys.stderr)
        sys.exit(2)
    except UserError as e:
        print(f"error: {one_line(e)}", file=sys.stderr)
        sys.exit(2)
    print(f"dataset: {out} ({sim_cfg.frames} frames, rig {sim_cfg.rig.name}, seed {sim_cfg.seed})")
    return out


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def main(cfg: DictConfig) -> None:
    run(cfg)


def _precheck_overrides(argv: list[str]) -> None:
    """Compose once before Hydra does, so an override Hydra rejects (unknown key, unknown group
    option, bad syntax) is reported as one line instead of Hydra's multi-line report."""
    from sim.config import ConfigError, check_group_overrides

    try:
        check_group_overrides(argv)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)
    if any(a.startswith("-") for a in argv):  # -m sweeps, --help, --cfg ...: leave to Hydra
        return
    overrides = [a for a in argv if not a.lstrip("+~").startswith(("hydra.", "hydra/"))]
    from hydra import compose, initialize_config_dir

    try:
        with initialize_config_dir(CONF_DIR, version_base="1.3"):
            compose("config", overrides=overrides)
    except Exception as e:  # Hydra's composition and override-parser errors
        text = " ".join(str(e).split())
        print(f"config error: {text}", file=sys.stderr)
        sys.exit(2)


def _keeps_sweep_dir(argv: list[str]) -> bool:
    """A sweep keeps Hydra's sweep directory when the user names one, or when its launcher writes
    job logs there (submitit / Slurm: the only record of a failed cluster job)."""
    return any(a.startswith(("hydra.sweep.dir=", "hydra/launcher=submitit", "hydra/launcher=slurm"))
               for a in argv)


def cli() -> None:
    argv = sys.argv[1:]
    _precheck_overrides(argv)
    if not any(a in ("-m", "--multirun") for a in argv) or _keeps_sweep_dir(argv):
        main()
        return
    # a sweep's multirun.yaml and per-job folders go to a temporary folder, removed afterwards
    import shutil
    import tempfile

    sweep_dir = tempfile.mkdtemp(prefix="sim-sweep-")
    sys.argv.append(f"hydra.sweep.dir={sweep_dir}")
    try:
        main()
    finally:
        shutil.rmtree(sweep_dir, ignore_errors=True)
