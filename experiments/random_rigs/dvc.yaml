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
          - render            # recorded in each split's data config (meta.json), images or not
          - output.shard_frames
    outs:
      - ${paths.sim_random}

  pretrain_random_rigs:
    wdir: ../..
    cmd: python -m pipeline.pose.stage pretrain --params params.yaml --run random_rigs
    deps:
      - sim                       # the pipeline runs the simulator's geometry, dataset reader, configs
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/detect
      - pipeline/metrics.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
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
          - pose.init_dir
          - pose_runs.random_rigs
    outs:
      - ${paths.pose_random_rigs}

  evaluate_random_rigs:
    wdir: ../..
    cmd:
      - python -m pipeline.pose.stage evaluate --params params.yaml --run random_rigs
      - python -m pipeline.pose.stage evaluate --params params.yaml --run random_rigs_on_basketball
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/detect
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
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
          - pose.init_dir
          - pose_runs.random_rigs
          - pose_runs.random_rigs_on_basketball
    metrics:
      - ${paths.metrics}/pose_random_rigs_panoptic.json:
          cache: false
      - ${paths.metrics}/pose_random_rigs_basketball.json:
          cache: false

  # The random-rig networks adapted without labels to the panoptic rig exactly as the default
  # study adapts the basketball ones (pose_runs.adapt_random_rigs_to_panoptic: the study's
  # pose.adapt with its own out_dir and metrics), scored on the study's target test split
  # against the same DLT and oracle: does label-free adaptation add to randomised-rig pretraining?
  adapt_random_rigs:
    wdir: ../..
    cmd: python -m pipeline.adapt.stage adapt --params params.yaml --run adapt_random_rigs_to_panoptic
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/detect
      - pipeline/metrics.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/adapt
      - pipeline/pose
      - pipeline/baselines
      - ${paths.pose_random_rigs}
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/target_adapt
      - ${paths.sim}/target_adapt_01
      - ${paths.sim}/target_adapt_02
      - ${paths.sim}/target_adapt_03
      - ${paths.sim}/target_adapt_04
    params:
      - params.yaml:
          - pose
          - pose_runs.adapt_random_rigs_to_panoptic
    outs:
      - ${paths.adapt}_random_rigs

  evaluate_adapt_random_rigs:
    wdir: ../..
    cmd: python -m pipeline.adapt.stage evaluate --params params.yaml --run adapt_random_rigs_to_panoptic
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/detect
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/adapt
      - pipeline/pose
      - pipeline/baselines
      - pipeline/metrics.py
      - ${paths.pose_random_rigs}
      - ${paths.adapt}_random_rigs
      - ${paths.pose_panoptic}
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/target_test
    params:
      - params.yaml:
          - pose
          - pose_runs.adapt_random_rigs_to_panoptic
    metrics:
      - ${paths.metrics}/adapt_random_rigs.json:
          cache: false
      - ${paths.metrics}/adapt_random_rigs_entropy.json:
          cache: false
    plots:
      - ${paths.metrics}/adapt_random_rigs_persons.csv:
          cache: false
          x: max_entropy
          y: mpjpe
          template: scatter
      - ${paths.metrics}/adapt_random_rigs_lambda.csv:
          cache: false
          x: lambda
          y: kept_fraction
          template: linear
      - ${paths.metrics}/adapt_random_rigs_epochs.csv:
          cache: false
          x: epoch
          y: test_mpjpe
          template: linear
