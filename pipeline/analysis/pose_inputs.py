"""Which input settings make the pose network carry over to another rig: train one setting of the
`pose` section, test it in-rig and on a second rig.

    python -m pipeline.analysis.pose_inputs --name metric_sigma --set cube.sigma_m=0.08 \
        --train data/sim/train data/sim/train_01 --variants fused camera_only

trains the study's network (params.yaml's `pose` section with the `--set` keys replaced) on the
`--train` datasets into data/analysis/pose_inputs/<name>/, then evaluates it with ground-truth
boxes (+ the section's box jitter, so the detector plays no part) on each `--test` dataset
(default: the basketball test split and the panoptic target test split of the study) and prints
one JSON line {"name", "train_s", "<test>": {"<variant>": MPJPE mm, "dlt": MPJPE mm}}. It is the
command behind docs/pose.md's input comparison (pixel vs metric heatmap sigma, one vs five training
sequences, LiDAR features). Resumable: finished checkpoints are reused.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


from sim.config import SIM_ROOT
from sim.errors import cli_entry
from sim.stage import apply_sets
from sim.typed_config import read_params


def run(params: str, name: str, sets: list[str], train: list[str], tests: list[str], variants: list[str],
        out_root: str = "data/analysis/pose_inputs") -> dict:
    from pipeline.pose.stage import PoseStageConfig, evaluate, pretrain

    p = Path(params)
    pose = dict(read_params(p).get("pose") or {})   # a missing/unreadable file: one line naming it
    pose.pop("adapt", None)
    pose = apply_sets(pose, "pose", sets)
    out = Path(out_root) / name
    pose.update(variants=list(variants), train_data=list(train), out_dir=str(out), detector_checkpoint="")
    base = PoseStageConfig.from_dict({**pose, "test_data": tests[0]})
    t0 = time.time()
    pretrain(base)
    result = {"name": name, "sets": sets, "train_s": round(time.time() - t0, 1)}
    for test in tests:
        tag = Path(test).name
        cfg = PoseStageConfig.from_dict({**pose, "test_data": test, "metrics": str(out / f"{tag}.json"),
                                         "per_joint_csv": str(out / f"{tag}_per_joint.csv")})
        table = evaluate(cfg)
        result[tag] = {m: table[m]["mpjpe"] for m in [*variants, "dlt"]}
    return result


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.pose_inputs", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--name", required=True, help="output folder under --out-root")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a key of the pose section, e.g. cube.sigma_m=0 or cube.lidar_features=stats")
    ap.add_argument("--train", nargs="+", default=[f"{SIM_ROOT}/train"])
    ap.add_argument("--test", nargs="+", default=[f"{SIM_ROOT}/test", f"{SIM_ROOT}/target_test"])
    ap.add_argument("--variants", nargs="+", default=["fused", "camera_only"])
    ap.add_argument("--out-root", default="data/analysis/pose_inputs")
    args = ap.parse_args(argv)
    print(json.dumps(run(args.params, args.name, args.set, args.train, args.test, args.variants, args.out_root)))


if __name__ == "__main__":
    main()
