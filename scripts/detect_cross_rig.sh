#!/usr/bin/env bash
# Cross-rig detection (docs/detection.md): Hydra experiment `detect_cross_rig` trains PointPillars
# on the panoptic rig, then evaluates it on the default study's basketball test split (with the
# basketball x/y range of params.yaml) and on the panoptic test split. Run after ./run.sh repro.
# Extra arguments are Hydra overrides for the panoptic side, e.g. detect.epochs=60.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
P=data/params_detect_cross_rig.yaml
[ -d data/sim/test ] || { echo "detect_cross_rig: data/sim/test not found: run ./run.sh repro first" >&2; exit 2; }
$PY -m sim.params --out "$P" +experiment=detect_cross_rig "$@"
$PY -m sim.stage --params "$P" --out-root data/sim_panoptic
$PY -m pipeline.detect.stage train --params "$P" --train data/sim_panoptic/train --out data/detect_cross_rig
$PY -m pipeline.detect.stage eval --params params.yaml --test data/sim/test \
  --checkpoint data/detect_cross_rig/pointpillars.pt \
  --metrics metrics/detect_cross_rig.json --pr metrics/detect_cross_rig_pr.csv
$PY -m pipeline.detect.stage eval --params "$P" --test data/sim_panoptic/test \
  --checkpoint data/detect_cross_rig/pointpillars.pt \
  --metrics metrics/detect_panoptic.json --pr metrics/detect_panoptic_pr.csv
