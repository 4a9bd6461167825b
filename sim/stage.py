"""DVC stage `simulate`: write every split listed under `splits` in params.yaml.

A split is `{seed, frames}` plus, optionally, anything else of the config (sim.config.SplitConfig):
`images: false` (LiDAR, labels and simulated 2D only, whatever `render` says: the detector's extra
training sequences need no camera images, which are most of the simulation time); a group by
option name (`rig: panoptic`, `lidar: multiline`, `render: none`, ...: composed from conf/ as the
command line would, so the option's own defaults come with it, e.g. the panoptic rig's Mid-40s) or
by a mapping merged into that section (`render: {scale: 0.5}`); `num_people`; and dotted keys in
`set` (`{rig.nodes.0.lidar: mid100, lidar.noise.range_sigma_m: 0.03}`), applied last. So a study
can hold its source and target rigs as splits:

    splits:
      train: {seed: 0, frames: 60}
      test_panoptic: {seed: 2000, frames: 20, rig: panoptic}
      test_random: {seed: 3000, frames: 20, rig: random, set: {rig.random.nodes: [3, 3]}}

Plain `dvc repro` does not compose Hydra configs, so this stage reads the committed params.yaml
(which `python -m sim.params` keeps equal to the composition of conf/) and composes conf/ only for
a split that selects a group option. Every split is validated (its keys, then what they imply:
sim/preflight.py) before the first one is written."""
from __future__ import annotations

import argparse
import copy
from pathlib import Path

import yaml

from sim.errors import cli_entry

# Sections a group choice may replace (those of the simulator; `detect`/`pose` stay the study's).
SIM_SECTIONS = ("rig", "lidar", "avatars", "motion", "render", "labels", "output")


def _compose_sections(overrides: tuple[str, ...]) -> dict:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from sim.app import CONF_DIR

    with initialize_config_dir(CONF_DIR, version_base="1.3"):
        cfg = OmegaConf.to_container(compose("config", overrides=list(overrides)), resolve=True)
    return {k: cfg.get(k) for k in SIM_SECTIONS}


def merge_mappings(base, update):
    """`base` with the keys of `update` replaced; mappings are merged key by key (a split's group
    mapping, a pose run over the pose section)."""
    if isinstance(base, dict) and isinstance(update, dict):
        out = dict(base)
        for k, v in update.items():
            out[k] = merge_mappings(base.get(k), v) if k in base else v
        return out
    return update


def set_dotted(cfg: dict, key: str, value, where: str) -> None:
    """cfg[a][b][0]... = value for key "a.b.0...", naming the split's key when a step is missing."""
    from sim.config import ConfigError

    parts = key.split(".")
    node = cfg
    for i, part in enumerate(parts[:-1]):
        nxt = None
        if isinstance(node, dict):
            if node.get(part) is None or node.get(part) == "default":  # a node's sensor left to
                node[part] = {}                                         # the rig's default: a new mapping
            nxt = node.get(part)
        elif isinstance(node, list):
            if not (part.isdigit() and int(part) < len(node)):
                raise ConfigError(f"{where}.{key}: index {part} is out of range ({len(node)} entries)")
            nxt = node[int(part)]
        if not isinstance(nxt, (dict, list)):
            raise ConfigError(f"{where}.{key}: {'.'.join(parts[:i + 1])} is not a section of the config")
        node = nxt
    last = parts[-1]
    if isinstance(node, list):
        if not (last.isdigit() and int(last) < len(node)):
            raise ConfigError(f"{where}.{key}: index {last} is out of range ({len(node)} entries)")
        node[int(last)] = value
    else:
        node[last] = value


def apply_sets(section: dict, name: str, sets) -> dict:
    """A copy of config section `name` with each "key=value" of `sets` set (a dotted key of the
    section, a YAML value), as the command lines' --set; a ConfigError naming the item."""
    from sim.config import ConfigError

    out = copy.deepcopy(section)
    for item in sets:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item}: expected key=value (a key of the {name} section)")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ConfigError(f"--set {item}: the value is not valid YAML") from None
        set_dotted({name: out}, f"{name}.{key.strip()}", parsed, "--set")
    return out


def split_params(params: dict, name: str, split: dict, out_root) -> dict:
    """The simulator's settings for one split: `params` with the split's seed, frame count, output
    directory and whatever else it sets (see the module doc; its keys are validated with the rest
    of the config by sim.config.load_config: SplitConfig)."""
    from sim.config import SPLIT_GROUPS

    cfg = copy.deepcopy(params)
    # `splits` (the default study's list) is no setting of one split's data (data_config leaves
    # it out): not carrying it means one split's config does not depend on the others
    cfg.update(seed=split["seed"], frames=split["frames"], out=str(Path(out_root) / name), splits={})
    choices = tuple(f"{g}={split[g]}" for g in SPLIT_GROUPS if isinstance(split.get(g), str))
    if choices:
        # the sections the choice changes, relative to conf/'s default composition (so a rig
        # option's own `override /lidar` comes along; other sections keep params.yaml's values)
        default, chosen = _compose_sections(()), _compose_sections(choices)
        for section in SIM_SECTIONS:
            if chosen[section] != default[section]:
                cfg[section] = chosen[section]
    for group in SPLIT_GROUPS:
        if isinstance(split.get(group), dict):
            cfg[group] = merge_mappings(cfg.get(group) or {}, split[group])
    if split.get("num_people") is not None:
        cfg.setdefault("rig", {})["num_people"] = split["num_people"]
    for key, value in (split.get("set") or {}).items():
        set_dotted(cfg, str(key), copy.deepcopy(value), f"splits.{name}.set")
    if split.get("images", True) is False:
        cfg["render"] = {**(cfg.get("render") or {}), "enabled": False}
    return cfg


def split_configs(params: dict, out_root, section: str = "splits") -> list:
    """Validated SimConfigs of every split under `section` (ConfigError naming the split and key
    on the first problem): nothing is simulated before all of them are known to be valid."""
    from sim.config import ConfigError, SplitConfig, build_dataclass, load_config
    from sim.preflight import preflight

    splits = params.get(section) or {}
    if not isinstance(splits, dict) or not splits:
        raise ConfigError(f"{section}: no splits to simulate")
    for name, split in splits.items():  # the splits' own keys first
        build_dataclass(SplitConfig, split, f"{section}.{name}")
    configs = []
    for name, split in splits.items():
        data = split_params(params, name, split, out_root)  # its errors name splits.<name>.set...
        try:
            sim_cfg = load_config(data)
        except ConfigError as e:
            raise ConfigError(f"{section}.{name}: {e}") from None
        preflight(sim_cfg)  # what the keys imply (rays, memory, disk, ...): sim/preflight.py
        configs.append(sim_cfg)
    return configs


def _workers(value) -> int | None:
    """--workers: None (each split's output.workers), a positive number, or 'auto'."""
    import os

    from sim.config import ConfigError

    if value is None:
        return None
    if str(value).strip().lower() == "auto":
        return max(1, min(os.cpu_count() or 1, 8))
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"--workers {value}: expected a number >= 1 or 'auto'")
    return n


@cli_entry
def main(argv=None) -> None:
    from sim.config import SIM_ROOT

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out-root", default=SIM_ROOT)
    ap.add_argument("--section", default="splits",
                    help="the params key that lists the splits (an experiment's own, e.g. random_rig_splits)")
    ap.add_argument("--workers", default=None,
                    help="shard worker processes for every split, instead of output.workers: a number, "
                         "or 'auto' (one per CPU core, at most 8). They stay warm from one split to the "
                         "next; the data do not depend on it")
    args = ap.parse_args(argv)
    from sim.config import ConfigError
    from sim.generate import generate_dataset

    workers = _workers(args.workers)

    from sim.typed_config import read_params

    params = read_params(args.params)
    try:
        configs = split_configs(params, args.out_root, args.section)
    except ConfigError as e:
        raise ConfigError(f"{args.params}: {e}") from None
    for sim_cfg in configs:
        generate_dataset(sim_cfg, workers=workers)
        print(f"simulate: wrote {sim_cfg.out} ({sim_cfg.frames} frames, rig {sim_cfg.rig.name}, "
              f"seed {sim_cfg.seed})")


if __name__ == "__main__":
    main()
