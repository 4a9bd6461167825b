# Experiment "pretrain on randomised rigs" (issue 11): not part of the default study.
#   dvc repro experiments/random_rigs/dvc.yaml      (runs the default study's stages it needs first)
# Parameters: params.yaml at the repository root (random_rig_splits, pose_runs.random_rigs*).
# ${paths.*}: the locations in the root params.yaml (DVC loads a params.yaml by default only beside
# dvc.yaml)
vars:
  - ../../params.yaml:paths
stages:
  simulate_random_rigs:
    wdir: ../..
    cmd: python -m sim.stage --params params.yaml --section random_rig_splits --out-root ${paths.sim_random}
    deps:
      - sim
      - conf/rig/random.yaml
      - conf/lidar
    params:
      - params.yaml:
          - seed
          - fps
          - raycaster
          - raycast_faces
          - lidar_sampling
          - random_rig_splits
          - lidar
          - avatars
          - motion
          - labels
    outs:
      - ${paths.sim_random}

  pretrain_random_rigs:
    wdir: ../..
    cmd: python -m pipeline.pose.stage pretrain --params params.yaml --run random_rigs
    deps:
      - pipeline/pose
      - pipeline/baselines
      - pipeline/crops.py
      - ${paths.sim_random}
    params:
      - params.yaml:
          - pose.model
          - pose.width
          - pose.beta
          - pose.variants
          - pose.cube
          - pose.train
          - pose.augment
          - pose.train_data
          - pose.test_data
          - pose.out_dir
          - pose.metrics
          - pose.per_joint_csv
          - pose.max_train_persons
          - pose.max_test_persons
          - pose.box_jitter
          - pose.crop_enlarge
          - pose.tta_views
          - pose.detector_checkpoint
          - pose.detector_match_m
          - pose.torch_threads
          - pose_runs.random_rigs
    outs:
      - ${paths.pose_random_rigs}

  evaluate_random_rigs:
    wdir: ../..
    cmd:
      - python -m pipeline.pose.stage evaluate --params params.yaml --run random_rigs
      - python -m pipeline.pose.stage evaluate --params params.yaml --run random_rigs_on_basketball
    deps:
      - pipeline/pose
      - pipeline/baselines
      - pipeline/metrics.py
      - ${paths.pose_random_rigs}
      - ${paths.sim}/target_test
      - ${paths.sim}/test
      - ${paths.detect}/pointpillars.pt
    params:
      - params.yaml:
          - pose.model
          - pose.width
          - pose.beta
          - pose.variants
          - pose.cube
          - pose.train
          - pose.augment
          - pose.train_data
          - pose.test_data
          - pose.out_dir
          - pose.metrics
          - pose.per_joint_csv
          - pose.max_train_persons
          - pose.max_test_persons
          - pose.box_jitter
          - pose.crop_enlarge
          - pose.tta_views
          - pose.detector_checkpoint
          - pose.detector_match_m
          - pose.torch_threads
          - pose_runs.random_rigs
          - pose_runs.random_rigs_on_basketball
    metrics:
      - ${paths.metrics}/pose_random_rigs_panoptic.json:
          cache: false
      - ${paths.metrics}/pose_random_rigs_basketball.json:
          cache: false
