#!/usr/bin/env bash
# The documented long pose run (docs/pose.md, "Long run"): Hydra experiment `pose_long` on 2 CPU
# cores. Run after ./run.sh repro (the test persons are cropped by the study's PointPillars,
# data/detect/pointpillars.pt). Extra arguments are Hydra overrides, e.g. pose.train.epochs=12.
# Resumable: rerunning continues from the last finished epoch (and skips finished shards).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
P=data/params_pose_long.yaml
[ -f data/detect/pointpillars.pt ] || {
  echo "pose_long: data/detect/pointpillars.pt not found: run ./run.sh repro first" >&2; exit 2; }
$PY -m sim.params --out "$P" +experiment=pose_long "$@"
$PY -m sim.stage --params "$P" --out-root data/sim_long
start=$(date +%s)
$PY -m pipeline.pose.stage pretrain --params "$P"
echo "pose_long: pretrain took $(( $(date +%s) - start )) s"
$PY -m pipeline.pose.stage evaluate --params "$P"            # detector crops -> metrics/pose_long.json
$PY -m sim.params --out data/params_pose_long_gt.yaml +experiment=pose_long "pose.detector_checkpoint=''" \
  pose.metrics=metrics/pose_long_gt_boxes.json pose.per_joint_csv=metrics/pose_long_gt_boxes_per_joint.csv "$@"
$PY -m pipeline.pose.stage evaluate --params data/params_pose_long_gt.yaml   # ground-truth boxes
