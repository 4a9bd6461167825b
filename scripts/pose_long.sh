#!/usr/bin/env bash
# The documented long pose run (docs/pose.md, "Long run"): Hydra experiment `pose_long` on 2 CPU
# cores. Run after ./run.sh repro (the test persons are cropped by the study's PointPillars,
# data/detect/pointpillars.pt). Extra arguments are Hydra overrides, e.g. pose.train.epochs=12;
# with pose.metrics=metrics/X.json the ground-truth-box evaluation writes metrics/X_gt_boxes.json.
# Resumable: rerunning continues from the last finished epoch (and skips finished shards).
source "$(dirname "$0")/experiment.sh"
P=data/params_pose_long.yaml
require data/detect/pointpillars.pt pose_long
compose_and_simulate pose_long "$P" paths.sim_long "$@"
start=$(date +%s)
$PY -m pipeline.pose.stage pretrain --params "$P"
echo "pose_long: pretrain took $(( $(date +%s) - start )) s"
$PY -m pipeline.pose.stage evaluate --params "$P"            # detector crops -> pose.metrics
# The same composed config with ground-truth boxes; its metric paths are derived from the run's
# own, so a user's pose.metrics override names both files and they never collide.
$PY -c '
import sys, yaml
params = yaml.safe_load(open(sys.argv[1]))
pose = params["pose"]
pose["detector_checkpoint"] = ""
pose["metrics"] = pose["metrics"].removesuffix(".json") + "_gt_boxes.json"
pose["per_joint_csv"] = pose["per_joint_csv"].removesuffix(".csv").removesuffix("_per_joint") + "_gt_boxes_per_joint.csv"
open(sys.argv[2], "w").write(yaml.safe_dump(params, sort_keys=False))
' "$P" data/params_pose_long_gt.yaml
$PY -m pipeline.pose.stage evaluate --params data/params_pose_long_gt.yaml   # ground-truth boxes
echo "pose_long: total $(( $(date +%s) - start )) s since pretrain start"
