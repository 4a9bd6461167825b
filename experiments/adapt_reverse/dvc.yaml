# Experiment "adaptation the other way round" (issue 10): not part of the default study.
#   dvc repro experiments/adapt_reverse/dvc.yaml   (runs the default study's stages it needs first)
# Panoptic in-rig networks trained from scratch on the panoptic rig's labelled splits
# (pose_runs.panoptic_scratch: the study's pretrain_panoptic starts from the basketball weights,
# so it cannot be the start of an adaptation TO basketball) adapted without labels to the
# basketball rig (four basketball training sequences read with labels=False), then scored on the
# basketball test split against DLT, direct transfer and the basketball in-rig oracle (the study's
# pretrain). Parameters: pose_runs.adapt_to_basketball over the pose section; docs/adapt.md.
vars:
  - ../../params.yaml:paths
stages:
  pretrain_panoptic_scratch:
    wdir: ../..
    cmd: python -m pipeline.pose.stage pretrain --params params.yaml --run panoptic_scratch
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
      - ${paths.sim}/target_train
      - ${paths.sim}/target_train_01
    params:
      - params.yaml:
          # the pose section but its `adapt` subsection (which only the adaptation stages read)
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
          - pose_runs.panoptic_scratch
    outs:
      - ${paths.pose_panoptic}_scratch

  adapt_reverse:
    wdir: ../..
    cmd: python -m pipeline.adapt.stage adapt --params params.yaml --run adapt_to_basketball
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
      - ${paths.pose_panoptic}_scratch
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/train_01
      - ${paths.sim}/train_02
      - ${paths.sim}/train_03
      - ${paths.sim}/train_04
    params:
      - params.yaml:
          - pose
          - pose_runs.adapt_to_basketball
    outs:
      - ${paths.adapt}_basketball

  evaluate_reverse:
    wdir: ../..
    cmd: python -m pipeline.adapt.stage evaluate --params params.yaml --run adapt_to_basketball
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
      - ${paths.pose_panoptic}_scratch
      - ${paths.adapt}_basketball
      - ${paths.pose}
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/test
    params:
      - params.yaml:
          - pose
          - pose_runs.adapt_to_basketball
    metrics:
      - ${paths.metrics}/adapt_basketball.json:
          cache: false
      - ${paths.metrics}/adapt_basketball_entropy.json:
          cache: false
    plots:
      - ${paths.metrics}/adapt_basketball_persons.csv:
          cache: false
          x: max_entropy
          y: mpjpe
          template: scatter
      - ${paths.metrics}/adapt_basketball_lambda.csv:
          cache: false
          x: lambda
          y: kept_fraction
          template: linear
      - ${paths.metrics}/adapt_basketball_epochs.csv:
          cache: false
          x: epoch
          y: test_mpjpe
          template: linear
