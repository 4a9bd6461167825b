# The study. Stage commands read params.yaml (the composition of conf/, kept in sync by
# `python -m sim.params`), because plain `dvc repro` does not compose Hydra configs.
# ${paths.NAME}: the dataset, checkpoint and metrics locations of params.yaml's `paths` section
# (DVC templating; a params.yaml beside dvc.yaml is loaded by default), written once in conf/config.yaml.
stages:
  simulate:
    # --workers auto: one shard process per core, kept warm over the 14 splits (2 cores: 74 -> 57 s,
    # byte-identical data; docs/benchmarks.md)
    cmd: python -m sim.stage --params params.yaml --out-root ${paths.sim} --workers auto
    deps:
      - sim
      # a split may pick a group option (e.g. rig: panoptic), read from conf/ at run time
      - conf/rig
      - conf/lidar
      - conf/avatars
      - conf/motion
      - conf/render
      # the simulator groups' defaults (generated from their dataclasses in sim/ by python -m sim.params)
      - conf/defaults/avatars.yaml
      - conf/defaults/motion.yaml
      - conf/defaults/render.yaml
      - conf/defaults/labels.yaml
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
      - ${paths.sim}/train
      - ${paths.sim}/train_01
      - ${paths.sim}/train_02
      - ${paths.sim}/train_03
      - ${paths.sim}/train_04
      - ${paths.sim}/test
      - ${paths.sim}/target_adapt
      - ${paths.sim}/target_adapt_01
      - ${paths.sim}/target_adapt_02
      - ${paths.sim}/target_adapt_03
      - ${paths.sim}/target_adapt_04
      - ${paths.sim}/target_test
      - ${paths.sim}/target_train
      - ${paths.sim}/target_train_01

  detect_train:
    cmd: python -m pipeline.detect.stage train --params params.yaml --train ${paths.sim}/train ${paths.sim}/train_01 ${paths.sim}/train_02 ${paths.sim}/train_03 ${paths.sim}/train_04 --out ${paths.detect}
    deps:
      - sim                       # the pipeline runs the simulator's geometry, dataset reader, configs
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/detect
      - ${paths.sim}/train
      - ${paths.sim}/train_01
      - ${paths.sim}/train_02
      - ${paths.sim}/train_03
      - ${paths.sim}/train_04
    params:
      - detect
    outs:
      - ${paths.detect}

  detect_eval:
    cmd: python -m pipeline.detect.stage eval --params params.yaml --test ${paths.sim}/test --checkpoint ${paths.detect}/pointpillars.pt --metrics ${paths.metrics}/detect.json --pr ${paths.metrics}/detect_pr.csv
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/detect
      - ${paths.sim}/test
      - ${paths.detect}/pointpillars.pt
    params:
      - detect
    metrics:
      - ${paths.metrics}/detect.json:
          cache: false
    plots:
      - ${paths.metrics}/detect_pr.csv:
          cache: false
          x: recall
          y: precision
          template: linear

  pretrain:
    cmd: python -m pipeline.pose.stage pretrain --params params.yaml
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
      - pipeline/pose
      - pipeline/baselines
      - pipeline/crops.py
      - ${paths.sim}/train
      - ${paths.sim}/train_01
      - ${paths.sim}/train_02
      - ${paths.sim}/train_03
      - ${paths.sim}/train_04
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
      - pose.init_dir
    outs:
      - ${paths.pose}

  evaluate:
    cmd: python -m pipeline.pose.stage evaluate --params params.yaml
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/pose
      - pipeline/baselines
      - pipeline/metrics.py
      - pipeline/crops.py
      - pipeline/detect
      - ${paths.pose}
      - ${paths.sim}/test
      - ${paths.detect}/pointpillars.pt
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
      - pose.init_dir
    metrics:
      - ${paths.metrics}/pose.json:
          cache: false
    plots:
      - ${paths.metrics}/pose_per_joint.csv:
          cache: false
          x: joint
          y: mpjpe
          template: bar_horizontal

  # The panoptic rig trained and tested in-rig (pose_runs.panoptic): the second in-rig row of the
  # pose table and the adaptation study's supervised oracle.
  pretrain_panoptic:
    cmd: python -m pipeline.pose.stage pretrain --params params.yaml --run panoptic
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
      - pipeline/pose
      - pipeline/baselines
      - pipeline/crops.py
      # pose_runs.panoptic.init_dir: fine-tuned from the basketball run's weights
      - ${paths.pose}
      - ${paths.sim}/target_train
      - ${paths.sim}/target_train_01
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
      - pose.init_dir
      - pose_runs.panoptic
    outs:
      - ${paths.pose_panoptic}

  evaluate_panoptic:
    cmd: python -m pipeline.pose.stage evaluate --params params.yaml --run panoptic
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/pose
      - pipeline/baselines
      - pipeline/metrics.py
      - pipeline/crops.py
      - pipeline/detect
      - ${paths.pose_panoptic}
      - ${paths.sim}/target_test
      - ${paths.detect}/pointpillars.pt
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
      - pose.init_dir
      - pose_runs.panoptic
    metrics:
      - ${paths.metrics}/pose_panoptic.json:
          cache: false
    plots:
      - ${paths.metrics}/pose_panoptic_per_joint.csv:
          cache: false
          x: joint
          y: mpjpe
          template: bar_horizontal

  # Unsupervised adaptation of the pretrained networks to the target rig (pose.adapt), then the
  # target test split: DLT, direct transfer, adapted and a supervised oracle on the same persons.
  adapt:
    cmd: python -m pipeline.adapt.stage adapt --params params.yaml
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
      - ${paths.pose}
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/target_adapt
      - ${paths.sim}/target_adapt_01
      - ${paths.sim}/target_adapt_02
      - ${paths.sim}/target_adapt_03
      - ${paths.sim}/target_adapt_04
    params:
      - pose
    outs:
      - ${paths.adapt}

  evaluate_target:
    cmd: python -m pipeline.adapt.stage evaluate --params params.yaml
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
      - ${paths.pose}
      - ${paths.adapt}
      - ${paths.pose_panoptic}
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/target_test
    params:
      - pose
    metrics:
      - ${paths.metrics}/adapt.json:
          cache: false
      - ${paths.metrics}/adapt_entropy.json:
          cache: false
    plots:
      # per test person: maximum joint entropy against MPJPE (direct transfer and adapted)
      - ${paths.metrics}/adapt_persons.csv:
          cache: false
          x: max_entropy
          y: mpjpe
          template: scatter
      # per lambda: the fraction of persons whose max entropy passes the gate, and their MPJPE
      - ${paths.metrics}/adapt_lambda.csv:
          cache: false
          x: lambda
          y: kept_fraction
          template: linear
      # per adaptation epoch: pseudo-labels that passed the gate, and the test MPJPE of its weights
      - ${paths.metrics}/adapt_epochs.csv:
          cache: false
          x: epoch
          y: test_mpjpe
          template: linear

  # The study report (docs/report.md): reports/study.md and a self-contained reports/study.html.
  # Optional inputs (metrics/adapt_ablation.json, the random-rigs experiment's metrics,
  # ../shared/licampose_examples) are read when present, so they are not deps: after writing them,
  # `dvc repro -f -s report` (-s: that stage alone; `-f` without it reruns every stage upstream).
  report:
    # --licampose-examples "": no real-frame overlay in the committed report (the example images
    # are licensed and stay outside the repository; docs/report.md says how to draw it locally)
    cmd: python -m pipeline.report --params params.yaml --out reports --licampose-examples ""
    deps:
      - sim
      - pipeline/__init__.py
      - pipeline/report
      - pipeline/adapt            # the report reads the adapt stage's config and its views evidence
      - pipeline/pose/infer.py
      - ${paths.metrics}/detect.json
      - ${paths.metrics}/detect_pr.csv
      - ${paths.metrics}/pose.json
      - ${paths.metrics}/pose_per_joint.csv
      - ${paths.metrics}/pose_panoptic.json
      - ${paths.metrics}/pose_panoptic_per_joint.csv
      - ${paths.metrics}/adapt.json
      - ${paths.metrics}/adapt_entropy.json
      - ${paths.metrics}/adapt_persons.csv
      - ${paths.pose}/fused.pt
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/test
      - ${paths.sim}/target_test
    params:
      - pose
      - pose_runs
    outs:
      - reports:
          cache: false
