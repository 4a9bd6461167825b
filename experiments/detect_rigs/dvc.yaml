# Experiment "detection on rigs it was not trained on" (issue 14): not part of the default study.
#   dvc repro experiments/detect_rigs/dvc.yaml      (runs the default study's detect_train first)
# Parameters: params.yaml at the repository root (detect, detect_rig_splits). The figures are in
# docs/detection.md ("Across rigs").
# ${paths.*}: the locations in the root params.yaml (DVC loads a params.yaml by default only beside
# dvc.yaml)
vars:
  - ../../params.yaml:paths
stages:
  simulate_detect_rigs:
    wdir: ../..
    cmd: python -m sim.stage --params params.yaml --section detect_rig_splits --out-root ${paths.sim_detect_rigs}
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
      - ${paths.sim_detect_rigs}

  evaluate_detect_rigs:
    wdir: ../..
    cmd: python -m pipeline.detect.rigs --params params.yaml --data-root ${paths.sim_detect_rigs} --checkpoint ${paths.detect}/pointpillars.pt --out ${paths.metrics}/detect_rigs.json
    deps:
      - pipeline/detect
      - ${paths.sim_detect_rigs}
      - ${paths.detect}/pointpillars.pt
    params:
      - params.yaml:
          - detect
          - detect_rig_splits
    metrics:
      - ${paths.metrics}/detect_rigs.json:
          cache: false
