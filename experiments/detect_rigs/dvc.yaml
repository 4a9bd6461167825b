# Experiment "detection on rigs it was not trained on" (issue 14): not part of the default study.
#   dvc repro experiments/detect_rigs/dvc.yaml      (runs the default study's detect_train first)
# Parameters: params.yaml at the repository root (detect, detect_rig_splits). The figures are in
# docs/detection.md ("Across rigs").
stages:
  simulate_detect_rigs:
    wdir: ../..
    cmd: python -m sim.stage --params params.yaml --section detect_rig_splits --out-root data/sim_detect_rigs
    deps:
      - sim
      - conf/rig
      - conf/lidar
    params:
      - params.yaml:
          - seed
          - fps
          - raycaster
          - raycast_faces
          - lidar_sampling
          - detect_rig_splits
          - lidar
          - avatars
          - motion
          - labels
    outs:
      - data/sim_detect_rigs

  evaluate_detect_rigs:
    wdir: ../..
    cmd: python -m pipeline.detect.rigs --params params.yaml --data-root data/sim_detect_rigs --checkpoint data/detect/pointpillars.pt --out metrics/detect_rigs.json
    deps:
      - pipeline/detect
      - data/sim_detect_rigs
      - data/detect/pointpillars.pt
    params:
      - params.yaml:
          - detect
          - detect_rig_splits
    metrics:
      - metrics/detect_rigs.json:
          cache: false
