# The study. Stage commands read params.yaml (the composition of conf/, kept in sync by
# `python -m sim.params`), because plain `dvc repro` does not compose Hydra configs.
stages:
  simulate:
    cmd: python -m sim.stage --params params.yaml --out-root data/sim
    deps:
      - sim
      # a split may pick a group option (e.g. rig: panoptic), read from conf/ at run time
      - conf/rig
      - conf/lidar
      - conf/avatars
      - conf/motion
      - conf/render
      - conf/labels
    params:
      - seed
      - fps
      - raycaster
      - raycast_faces
      - lidar_sampling
      - splits
      - rig
      - lidar
      - avatars
      - motion
      - render
      - labels
      - output.shard_frames
    outs:
      - data/sim/train
      - data/sim/train_01
      - data/sim/train_02
      - data/sim/train_03
      - data/sim/train_04
      - data/sim/test
      - data/sim/target_adapt
      - data/sim/target_test
      - data/sim/target_train

  detect_train:
    cmd: python -m pipeline.detect.stage train --params params.yaml --train data/sim/train data/sim/train_01 data/sim/train_02 data/sim/train_03 data/sim/train_04 --out data/detect
    deps:
      - pipeline/detect
      - data/sim/train
      - data/sim/train_01
      - data/sim/train_02
      - data/sim/train_03
      - data/sim/train_04
    params:
      - detect
    outs:
      - data/detect

  detect_eval:
    cmd: python -m pipeline.detect.stage eval --params params.yaml --test data/sim/test --checkpoint data/detect/pointpillars.pt --metrics metrics/detect.json --pr metrics/detect_pr.csv
    deps:
      - pipeline/detect
      - data/sim/test
      - data/detect/pointpillars.pt
    params:
      - detect
    metrics:
      - metrics/detect.json:
          cache: false
    plots:
      - metrics/detect_pr.csv:
          cache: false
          x: recall
          y: precision
          template: linear

  pretrain:
    cmd: python -m pipeline.pose.stage pretrain --params params.yaml
    deps:
      - pipeline/pose
      - pipeline/crops.py
      - data/sim/train
      - data/sim/train_01
      - data/sim/train_02
      - data/sim/train_03
      - data/sim/train_04
    params:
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
    outs:
      - data/pose

  evaluate:
    cmd: python -m pipeline.pose.stage evaluate --params params.yaml
    deps:
      - pipeline/pose
      - pipeline/baselines
      - pipeline/metrics.py
      - pipeline/crops.py
      - pipeline/detect
      - data/pose
      - data/sim/test
      - data/detect/pointpillars.pt
    params:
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
    metrics:
      - metrics/pose.json:
          cache: false
    plots:
      - metrics/pose_per_joint.csv:
          cache: false
          x: joint
          y: mpjpe
          template: bar_horizontal

  # The panoptic rig trained and tested in-rig (pose_runs.panoptic): the second in-rig row of the
  # pose table and the adaptation study's supervised oracle.
  pretrain_panoptic:
    cmd: python -m pipeline.pose.stage pretrain --params params.yaml --run panoptic
    deps:
      - pipeline/pose
      - pipeline/crops.py
      - data/sim/target_train
    params:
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
      - pose_runs.panoptic
    outs:
      - data/pose_panoptic

  evaluate_panoptic:
    cmd: python -m pipeline.pose.stage evaluate --params params.yaml --run panoptic
    deps:
      - pipeline/pose
      - pipeline/baselines
      - pipeline/metrics.py
      - pipeline/crops.py
      - pipeline/detect
      - data/pose_panoptic
      - data/sim/target_test
      - data/detect/pointpillars.pt
    params:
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
      - pose_runs.panoptic
    metrics:
      - metrics/pose_panoptic.json:
          cache: false
    plots:
      - metrics/pose_panoptic_per_joint.csv:
          cache: false
          x: joint
          y: mpjpe
          template: bar_horizontal

  # Unsupervised adaptation of the pretrained networks to the target rig (pose.adapt), then the
  # target test split: DLT, direct transfer, adapted and a supervised oracle on the same persons.
  adapt:
    cmd: python -m pipeline.adapt.stage adapt --params params.yaml
    deps:
      - pipeline/adapt
      - pipeline/pose
      - data/pose
      - data/detect/pointpillars.pt
      - data/sim/target_adapt
    params:
      - pose
    outs:
      - data/adapt

  evaluate_target:
    cmd: python -m pipeline.adapt.stage evaluate --params params.yaml
    deps:
      - pipeline/adapt
      - pipeline/pose
      - pipeline/baselines
      - pipeline/metrics.py
      - data/pose
      - data/adapt
      - data/pose_panoptic
      - data/detect/pointpillars.pt
      - data/sim/target_test
    params:
      - pose
    metrics:
      - metrics/adapt.json:
          cache: false
      - metrics/adapt_entropy.json:
          cache: false
    plots:
      # per test person: maximum joint entropy against MPJPE (direct transfer and adapted)
      - metrics/adapt_persons.csv:
          cache: false
          x: max_entropy
          y: mpjpe
          template: scatter
      # per lambda: the fraction of persons whose max entropy passes the gate, and their MPJPE
      - metrics/adapt_lambda.csv:
          cache: false
          x: lambda
          y: kept_fraction
          template: linear
      # per adaptation epoch: pseudo-labels that passed the gate, and the test MPJPE of its weights
      - metrics/adapt_epochs.csv:
          cache: false
          x: epoch
          y: test_mpjpe
          template: linear

  # The study report (docs/report.md): reports/study.md and a self-contained reports/study.html.
  # Optional inputs (metrics/adapt_ablation.json, the random-rigs experiment's metrics,
  # ../shared/licampose_examples) are read when present, so they are not deps: after writing them,
  # `dvc repro -f report`.
  report:
    # --licampose-examples "": no real-frame overlay in the committed report (the example images
    # are licensed and stay outside the repository; docs/report.md says how to draw it locally)
    cmd: python -m pipeline.report --params params.yaml --out reports --licampose-examples ""
    deps:
      - pipeline/report
      - pipeline/pose/infer.py
      - sim/preview.py
      - metrics/detect.json
      - metrics/detect_pr.csv
      - metrics/pose.json
      - metrics/pose_per_joint.csv
      - metrics/pose_panoptic.json
      - metrics/pose_panoptic_per_joint.csv
      - metrics/adapt.json
      - metrics/adapt_entropy.json
      - metrics/adapt_persons.csv
      - data/pose/fused.pt
      - data/detect/pointpillars.pt
      - data/sim/test
      - data/sim/target_test
    params:
      - pose
      - pose_runs
    outs:
      - reports:
          cache: false
