"""Cross-rig detection metrics: both detectors, with and without the static-background model, on
one test sequence of every rig listed under a params key (default `detect_rig_splits`, simulated
by `python -m sim.stage --params params.yaml --section detect_rig_splits --out-root
data/sim_detect_rigs`):

    python -m pipeline.detect.rigs --params params.yaml --out metrics/detect_rigs.json

writes {"<rig>": {"pointpillars": {"AP50_3d", "AP70_3d", "MOTA"}, "cluster": {...},
"pointpillars+background": {...}, "cluster+background": {...}, "num_frames": N}, ...,
"mean": {same methods: the unweighted mean over the rigs}}. "pointpillars"/"cluster" are the
plain detectors; "+background" runs them through pipeline.detect.background with the params'
`detect.background` settings switched on. Scoring is the detect stage's (stage.score_sequence).
The experiment pipeline is experiments/detect_rigs/dvc.yaml (not part of the default study)."""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from pipeline.cli import check_output_path
from sim.atomic import write_json_atomic
from sim.config import ConfigError
from sim.errors import UserError, cli_entry
from sim.typed_config import read_params

from . import covering, rig_area
from .background import sequence_detector
from .stage import _sim_dataset, eval_detectors, load_params, score_sequence
from .train import FINAL_NAME

KEYS = ("AP50_3d", "AP70_3d", "MOTA")
BACKGROUND_SUFFIX = "+background"


def rig_splits(params_path, section: str) -> list[str]:
    """The split names under `section` of the params file, in file order (one-line errors)."""
    splits = read_params(params_path).get(section)
    if not isinstance(splits, dict) or not splits:
        raise ConfigError(f"{params_path}: {section}: no rig splits listed (a mapping of split names)")
    return list(splits)


def run_rigs(cfg, rig_dirs: dict, checkpoint, out_path, *, dataset_factory=_sim_dataset,
             methods=("pointpillars", "cluster")) -> dict:
    """Score every method with and without the background model on each rig's sequence; writes
    and returns the metrics. `rig_dirs`: rig name -> split directory (all checked first)."""
    missing = [str(d) for d in rig_dirs.values() if not Path(d).is_dir()]
    if missing:
        raise UserError(f"{missing[0]}: rig split not found (simulate it first: python -m sim.stage "
                        f"--section detect_rig_splits ...)")
    detectors = eval_detectors(cfg, checkpoint, methods)      # a bad checkpoint fails before any work
    background = replace(cfg.background, enabled=True).validate()
    out: dict = {}
    for rig, path in rig_dirs.items():
        dataset = dataset_factory(path)
        # a fresh wrapper per sequence: the background of one rig never leaks into another
        area = rig_area(dataset)          # each rig's grid covers its area (pipeline.detect.covering)
        runs = {m: covering(d, area) for m, d in detectors.items()}
        runs.update({m + BACKGROUND_SUFFIX: sequence_detector(covering(d, area), background) for m, d in detectors.items()})
        metrics, _ = score_sequence(dataset, runs, cfg, path)
        out[rig] = {m: {k: metrics[m][k] for k in KEYS} for m in runs}
        out[rig]["num_frames"] = len(dataset)
        print(f"detect rigs: {rig}: " + ", ".join(
            f"{m} {out[rig][m]['AP50_3d']:.1f}/{out[rig][m]['AP70_3d']:.1f}/{out[rig][m]['MOTA']:.1f}"
            for m in runs), flush=True)
    names = [m for m in out[next(iter(out))] if m != "num_frames"]
    out["mean"] = {m: {k: round(sum(out[r][m][k] for r in rig_dirs) / len(rig_dirs), 3) for k in KEYS}
                   for m in names}
    write_json_atomic(out_path, out)
    return out


@cli_entry
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.detect.rigs", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="params.yaml")
    parser.add_argument("--section", default="detect_rig_splits", help="params key listing the rig splits")
    parser.add_argument("--data-root", default="data/sim_detect_rigs", help="folder holding one split per rig")
    parser.add_argument("--checkpoint", default=f"data/detect/{FINAL_NAME}")
    parser.add_argument("--out", default="metrics/detect_rigs.json")
    args = parser.parse_args(argv)
    check_output_path(args.out, "--out")
    cfg = load_params(args.params)
    rigs = rig_splits(args.params, args.section)
    out = run_rigs(cfg, {r: Path(args.data_root) / r for r in rigs}, args.checkpoint, args.out)
    print(json.dumps(out["mean"], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
