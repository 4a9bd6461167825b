#!/usr/bin/env bash
# Cross-rig detection (docs/detection.md): Hydra experiment `detect_cross_rig` trains PointPillars
# on the panoptic rig, then evaluates it on the default study's basketball test split (with the
# basketball x/y range of params.yaml) and on the panoptic test split. Run after ./run.sh repro.
# Extra arguments are Hydra overrides for the panoptic side, e.g. detect.epochs=60.
source "$(dirname "$0")/experiment.sh"
P=data/params_detect_cross_rig.yaml
require data/sim/test detect_cross_rig
compose_and_simulate detect_cross_rig "$P" data/sim_panoptic "$@"
# every split but the test split is training data (train and the LiDAR-only train_01..04)
mapfile -t TRAIN < <(training_splits "$P" data/sim_panoptic)
$PY -m pipeline.detect.stage train --params "$P" --train "${TRAIN[@]}" --out data/detect_cross_rig
$PY -m pipeline.detect.stage eval --params params.yaml --test data/sim/test \
  --checkpoint data/detect_cross_rig/pointpillars.pt \
  --metrics metrics/detect_cross_rig.json --pr metrics/detect_cross_rig_pr.csv
$PY -m pipeline.detect.stage eval --params "$P" --test data/sim_panoptic/test \
  --checkpoint data/detect_cross_rig/pointpillars.pt \
  --metrics metrics/detect_panoptic.json --pr metrics/detect_panoptic_pr.csv
