"""How many views the adaptation's 2D term can average over on a target, before adapting to it:
the detector's boxes linked to each view's unordered 2D detections exactly as the adapt stage
builds its samples (no label read), then, per detected joint, the number of views it is seen in.

    python -m pipeline.analysis.views --params params.yaml DATA [DATA ...] [--out FILE]
    python -m pipeline.analysis.views --params params.yaml --rig NAME [--rig NAME ...]

DATA: simulated datasets, e.g. one sequence of a rig you consider, `python -m sim rig=NAME
seed=2000 frames=20 render=none out=/tmp/views/NAME`; `--rig NAME` (a conf/rig option: a preset
or your own rig file) simulates that sequence itself (`--seed`, `--frames`; no images, in a
temporary folder removed afterwards), so a rig is counted before it is built. Prints per dataset its rig, cameras,
label-free persons, the mean views per detected joint (`views_per_joint`, the figure the adapt
stage writes to adapt_log.json and warns on under pipeline.adapt.loop.FEW_VIEWS_PER_JOINT) and
the shares of joints seen in two and in three or more views. Measured over sixteen target rigs,
under 3 views per joint the adaptation made the fused network worse on 6 of the 8, at 3 or more
better on 7 of the 8 (docs/adapt.md, "How many views"; pipeline.adapt.loop.FEW_VIEWS_EVIDENCE).
"""
from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry


def view_counts(samples) -> dict:
    """The label-free view statistics of adaptation samples (PersonSamples with det2d (V, J, 3))."""
    from pipeline.adapt.loop import joint_view_counts, views_per_joint

    seen = joint_view_counts(samples)
    return {"persons": len(samples), "views_per_joint": round(views_per_joint(samples), 2),
            "share_two_views": round(float((seen >= 2).mean()), 3) if len(seen) else 0.0,
            "share_three_views": round(float((seen >= 3).mean()), 3) if len(seen) else 0.0}


def simulated_sequence(rig: str, out, seed: int = 2000, frames: int = 20, lidar: bool = True) -> Path:
    """One sequence of conf/rig option `rig` at `out` (render=none: the 2D detections come from
    the labels, so no images are needed to count views); lidar=False removes every node's LiDAR
    (a camera-only copy of the rig). A bad rig name or key is one line."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from sim.app import CONF_DIR
    from sim.config import load_config
    from sim.generate import generate_dataset

    try:
        with initialize_config_dir(CONF_DIR, version_base="1.3"):
            raw = compose("config", overrides=[f"rig={rig}", f"seed={seed}", f"frames={frames}", "render=none"])
    except Exception as e:                      # Hydra's composition errors (an unknown rig option)
        text = " ".join(str(e).split()).split(" Config search path")[0]   # Hydra appends its search path
        raise UserError(f"--rig {rig}: {text}") from None
    if not lidar:
        with open_dict(raw):
            for node in raw.rig.nodes:
                node.lidar = None
    return generate_dataset(load_config(raw), out=Path(out))


def run(params: str, paths) -> dict:
    from pipeline.adapt.data import detector_boxes, target_samples
    from pipeline.adapt.stage import _detector, load_configs
    from pipeline.detect import covering, rig_area
    from sim.dataset import SimDataset, rig_name_of

    for p in paths:                                        # every path checked first
        if not Path(p, "meta.json").is_file():
            raise UserError(f"{p}: not a simulated dataset (no meta.json; e.g. python -m sim rig=NAME "
                            f"seed=2000 frames=20 render=none out={p})")
    pose_cfg, cfg = load_configs(params)
    datasets = [SimDataset(p) for p in paths]
    detector, source = _detector(pose_cfg)
    dcfg = replace(cfg.data_config(pose_cfg.crop_enlarge), max_persons=10 ** 9)
    out = {}
    for path, ds in zip(paths, datasets):
        samples, _ = target_samples(ds, detector_boxes(covering(detector, rig_area(ds))), dcfg, seed=cfg.seed)
        out[str(path)] = {"rig": rig_name_of(ds.meta), "cameras": len(ds.rig.cameras), "crops": source,
                          **view_counts(samples)}
    return out


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.views", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="*", help="simulated dataset directories")
    ap.add_argument("--rig", action="append", default=[], metavar="NAME",
                    help="a conf/rig option to simulate one sequence of and count (repeatable)")
    ap.add_argument("--seed", type=int, default=2000, help="--rig: the sequence's seed (default 2000)")
    ap.add_argument("--frames", type=int, default=20, help="--rig: the sequence's frames (default 20)")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", default=None, help="also write the figures to this JSON file")
    a = ap.parse_args(argv)
    if not a.data and not a.rig:
        ap.error("give simulated dataset directories or --rig NAME")
    with tempfile.TemporaryDirectory(prefix="views_") as tmp:
        paths = [*a.data, *(str(simulated_sequence(r, Path(tmp) / f"rig{k}", a.seed, a.frames))
                            for k, r in enumerate(a.rig))]
        counts = run(a.params, paths)
    # a --rig sequence lived in the temporary folder: it is named by its rig, not that path
    labels = [*a.data, *(f"--rig {r}" for r in a.rig)]
    result = {label: counts[str(p)] for label, p in zip(labels, paths)}
    for path, r in result.items():
        cams = f"{r['cameras']} camera" + ("s" if r["cameras"] != 1 else "")
        print(f"{path}: rig {r['rig']}, {cams}, {r['persons']} persons, a detected joint in "
              f"{r['views_per_joint']:.2f} views on average ({100 * r['share_two_views']:.0f} % in two or more, "
              f"{100 * r['share_three_views']:.0f} % in three or more)")
    if a.out:
        write_json_atomic(a.out, result)


if __name__ == "__main__":
    main()
