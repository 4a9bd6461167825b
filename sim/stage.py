"""DVC stage `simulate`: write every split listed under `splits` in params.yaml.

A split is `{seed, frames}` and optionally `images: false` (LiDAR, labels and simulated 2D only,
whatever `render` says: the detector's extra training sequences need no camera images, which are
most of the simulation time). Plain `dvc repro` does not compose Hydra configs, so this stage reads
the committed params.yaml (which `python -m sim.params` keeps equal to the composition of conf/)."""
from __future__ import annotations

import argparse
import copy
from pathlib import Path

import yaml

from sim.errors import cli_entry


def split_params(params: dict, name: str, split: dict, out_root) -> dict:
    """The simulator's settings for one split: `params` with the split's seed, frame count and
    output directory, and camera images switched off by `images: false` (the split's keys are
    validated with the rest of the config by sim.config.load_config: SplitConfig)."""
    cfg = copy.deepcopy(params)
    cfg.update(seed=split["seed"], frames=split["frames"], out=str(Path(out_root) / name))
    if split.get("images", True) is False:
        cfg["render"] = {**(cfg.get("render") or {}), "enabled": False}
    return cfg


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out-root", default="data/sim")
    args = ap.parse_args(argv)
    from sim.config import ConfigError, SplitConfig, build_dataclass, load_config
    from sim.generate import generate_dataset
    from sim.preflight import preflight

    try:
        params = yaml.safe_load(Path(args.params).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ConfigError(f"{args.params}: {str(e).splitlines()[0]}") from None
    if not isinstance(params, dict):
        raise ConfigError(f"{args.params}: expected a mapping of parameters")
    splits = params.get("splits") or {}
    if not splits:
        raise ConfigError(f"{args.params}: splits: no splits to simulate")
    # every split is validated (keys and what they imply) before the first one is written
    configs = []
    for name, split in splits.items():
        build_dataclass(SplitConfig, split, f"splits.{name}")  # its keys, before they are used
        sim_cfg = load_config(split_params(params, name, split, args.out_root))
        preflight(sim_cfg)
        configs.append(sim_cfg)
    for sim_cfg in configs:
        generate_dataset(sim_cfg)
        print(f"simulate: wrote {sim_cfg.out} ({sim_cfg.frames} frames, seed {sim_cfg.seed})")


if __name__ == "__main__":
    main()
