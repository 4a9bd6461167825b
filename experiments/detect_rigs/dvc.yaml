# Experiment "detection on rigs it was not trained on" (issue 14): not part of the default study.
#   dvc repro experiments/detect_rigs/dvc.yaml      (runs the default study's detect_train first)
# Parameters: params.yaml at the repository root (detect, detect_rig_splits, detect_train_rig_splits).
# Two detectors are scored on the same test rigs: the study's (trained on the basketball rig only:
# metrics/detect_rigs.json) and one trained across rigs and clutter (detect_train_rig_splits:
# metrics/detect_rigs_multirig.json). The figures are in docs/detection.md ("Across rigs").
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
          - rig               # the basketball split keeps params.yaml's rig section
          - render            # recorded in each split's data config (meta.json), images or not
          - output.shard_frames
    outs:
      - ${paths.sim_detect_rigs}

  evaluate_detect_rigs:
    wdir: ../..
    cmd: python -m pipeline.detect.rigs --params params.yaml --data-root ${paths.sim_detect_rigs} --checkpoint ${paths.detect}/pointpillars.pt --out ${paths.metrics}/detect_rigs.json
    deps:
      - sim                       # the pipeline runs the simulator's geometry, dataset reader, configs
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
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

  # training data across rigs: the presets and randomised rigs, about half with static clutter
  simulate_detect_train_rigs:
    wdir: ../..
    cmd: python -m sim.stage --params params.yaml --section detect_train_rig_splits --out-root ${paths.sim_detect_train_rigs}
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
          - detect_train_rig_splits
          - lidar
          - avatars
          - motion
          - labels
          - rig               # the basketball split keeps params.yaml's rig section
          - render            # recorded in each split's data config (meta.json), images or not
          - output.shard_frames
    outs:
      - ${paths.sim_detect_train_rigs}

  # PointPillars on all twelve training sequences (the study's detect settings); its box refiner
  # on those and the default study's five basketball sequences (~5,000 persons; the refiner is
  # cheap to train), for 32 epochs, its crops cut 0.3 m above the proposal's top (overhead
  # lamps) and split between neighbouring detections (docs/detection.md, "Across rigs")
  detect_train_multirig:
    wdir: ../..
    cmd: >-
      python -m pipeline.detect.stage train --params params.yaml --out ${paths.detect_multirig}
      --train ${paths.sim_detect_train_rigs}/basketball_a ${paths.sim_detect_train_rigs}/basketball_b
      ${paths.sim_detect_train_rigs}/heterogeneous ${paths.sim_detect_train_rigs}/mvor
      ${paths.sim_detect_train_rigs}/panoptic_a ${paths.sim_detect_train_rigs}/panoptic_b
      ${paths.sim_detect_train_rigs}/random_1406 ${paths.sim_detect_train_rigs}/random_1407
      ${paths.sim_detect_train_rigs}/random_1408 ${paths.sim_detect_train_rigs}/random_1409
      ${paths.sim_detect_train_rigs}/random_1410 ${paths.sim_detect_train_rigs}/random_1411
      --refiner-train ${paths.sim_detect_train_rigs}/basketball_a ${paths.sim_detect_train_rigs}/basketball_b
      ${paths.sim_detect_train_rigs}/heterogeneous ${paths.sim_detect_train_rigs}/mvor
      ${paths.sim_detect_train_rigs}/panoptic_a ${paths.sim_detect_train_rigs}/panoptic_b
      ${paths.sim_detect_train_rigs}/random_1406 ${paths.sim_detect_train_rigs}/random_1407
      ${paths.sim_detect_train_rigs}/random_1408 ${paths.sim_detect_train_rigs}/random_1409
      ${paths.sim_detect_train_rigs}/random_1410 ${paths.sim_detect_train_rigs}/random_1411
      ${paths.sim}/train ${paths.sim}/train_01 ${paths.sim}/train_02 ${paths.sim}/train_03 ${paths.sim}/train_04
      --set refiner.epochs=32 --set refiner.crop_top=0.3 --set refiner.split_neighbours=true
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/detect
      - ${paths.sim_detect_train_rigs}
      - ${paths.sim}/train
      - ${paths.sim}/train_01
      - ${paths.sim}/train_02
      - ${paths.sim}/train_03
      - ${paths.sim}/train_04
    params:
      - params.yaml:
          - detect
    outs:
      - ${paths.detect_multirig}

  evaluate_detect_rigs_multirig:
    wdir: ../..
    cmd: python -m pipeline.detect.rigs --params params.yaml --data-root ${paths.sim_detect_rigs} --checkpoint ${paths.detect_multirig}/pointpillars.pt --out ${paths.metrics}/detect_rigs_multirig.json
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/detect
      - ${paths.sim_detect_rigs}
      - ${paths.detect_multirig}/pointpillars.pt
    params:
      - params.yaml:
          - detect
          - detect_rig_splits
    metrics:
      - ${paths.metrics}/detect_rigs_multirig.json:
          cache: false
