#!/usr/bin/env bash
# The long detection run (docs/detection.md, "Long run"): Hydra experiment `detect_long` trains
# PointPillars on the ten long-run sequences (data/sim_long, shared with scripts/pose_long.sh) and
# evaluates it on the default study's basketball test split. Run after ./run.sh repro. Extra
# arguments are Hydra overrides, e.g. detect.epochs=40. Resumable: rerunning continues after the
# last finished epoch (data/detect_long/checkpoints) and skips finished shards.
source "$(dirname "$0")/experiment.sh"
P=data/params_detect_long.yaml
require data/sim/test detect_long
compose_and_simulate detect_long "$P" paths.sim_long "$@"
# every split of the experiment but its test split is training data
mapfile -t TRAIN < <(training_splits "$P" "$(param "$P" paths.sim_long)")
start=$(date +%s)
$PY -m pipeline.detect.stage train --params "$P" --train "${TRAIN[@]}" --out data/detect_long
echo "detect_long: training took $(( $(date +%s) - start )) s"
$PY -m pipeline.detect.stage eval --params "$P" --test data/sim/test \
  --checkpoint data/detect_long/pointpillars.pt \
  --metrics metrics/detect_long.json --pr metrics/detect_long_pr.csv
