# The default config: `python -m sim` writes a dataset of the basketball rig; `dvc repro` runs the
# study (params.yaml is the composition of this file: regenerate it with `python -m sim.params`).
# defaults/*: every key of a section at its default, generated from the section's dataclass by
# `python -m sim.params` (the one place a default is written); the groups and sections below set
# only the study's choices over them.
defaults:
  - lidar: mid100         # before rig: a rig preset may pick its LiDAR model (override /lidar)
  - rig: basketball
  - defaults/avatars         # sim.avatars.AvatarConfig
  - avatars: default
  - defaults/motion          # sim.motion.clip.MotionConfig
  - motion: library
  - defaults/render          # sim.render.RenderConfig
  - render: default
  - defaults/labels          # sim.config.LabelConfig
  - labels: default
  - defaults/output          # sim.config.OutputConfig
  - output: default
  - defaults/detect          # pipeline.detect.config.DetectorConfig
  - detector: pointpillars   # -> section `detect` (pipeline/detect, docs/detection.md)
  - defaults/pose            # pipeline.pose.stage.PoseStageConfig
  - defaults/pose_adapt      # pipeline.adapt.stage.AdaptStageConfig (pose.adapt)
  - model: fast              # -> section `pose` (network + cube; pipeline/pose, docs/pose.md)
  - override hydra/job_logging: stdout   # messages to the console, no <job>.log file
  - _self_

# Hydra writes nothing into the current folder: no outputs/<date>/<time>/ run directory, no .hydra/
# copy of the config (each dataset's meta.json records its config). `-m` sweeps get a temporary
# sweep directory that sim.app removes afterwards (a Slurm/submitit sweep keeps its logs here).
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}

# Where datasets, checkpoints and metrics live. Each location is written once, here: the sections
# below refer to it as ${paths.NAME}, and so do dvc.yaml and experiments/*/dvc.yaml (DVC templating
# from params.yaml): `dvc exp run -S paths.sim=/scratch/sim` moves the study's datasets for every
# stage at once. Resolved in params.yaml, so the stages read plain paths.
paths:
  sim: data/sim                        # the default study's simulated splits: <sim>/<split>
  detect: data/detect                  # detect_train: <detect>/pointpillars.pt
  pose: data/pose                      # pretrain: <pose>/<variant>.pt
  pose_panoptic: data/pose_panoptic    # pose_runs.panoptic (the adaptation's supervised oracle)
  adapt: data/adapt                    # adapt: <adapt>/<variant>.pt (the ablation: <adapt>_ablation/)
  metrics: metrics                     # every stage's metrics and plot tables
  # the experiments beside the study (experiments/*/dvc.yaml)
  sim_random: data/sim_random          # random_rig_splits
  pose_random_rigs: data/pose_random_rigs   # pose_runs.random_rigs*
  sim_detect_rigs: data/sim_detect_rigs     # detect_rig_splits
  sim_detect_train_rigs: data/sim_detect_train_rigs   # detect_train_rig_splits
  detect_multirig: data/detect_multirig     # detect_train_multirig: <detect_multirig>/pointpillars.pt

seed: 0
frames: 20
fps: 10.0
out: ${paths.sim}/${rig.name}_s${seed}
raycaster: open3d        # ray casting backend: open3d (default, fastest measured) | embree
lidar_sampling: raycast  # raycast (rays from each LiDAR) | depth_image (the paper's: rosette samples of a depth image)
raycast_faces: 4000      # triangles of each body's ray-casting proxy (0 = the full 27,420-face mesh)

# The rig the study adapts to: a conf/rig option, a preset or your own (`python -m sim.rigs import
# calibration.json ... --out conf/rig/NAME.yaml`). Every target_* split below simulates it, so
# `dvc exp run -S study.target_rig=NAME` runs the whole adaptation study (oracle, adaptation, target
# evaluation, report) against that rig; the basketball source splits stay as they are. params.yaml
# holds the resolved splits: change it here or with -S (or `python -m sim.params study.target_rig=NAME`),
# not by editing params.yaml's study key alone.
study:
  target_rig: panoptic

# What the DVC `simulate` stage writes (data/sim/<split>); the test split uses unseen seeds, so
# unseen avatars and motion.
# train_01..04: four more sequences (40 more avatars) for the detector only, without camera images
# (cheap: LiDAR at ~12 frames/s); body variety is what the box refiner learns from (docs/detection.md:
# on validation sequences AP70 3D rose from 53/69/74 to 66/67/77 with them, AP50 81 -> 97 on the
# hardest).
splits:
  train: {seed: 0, frames: 60}
  train_01: {seed: 1, frames: 60, images: false}
  train_02: {seed: 2, frames: 60, images: false}
  train_03: {seed: 3, frames: 60, images: false}
  train_04: {seed: 4, frames: 60, images: false}
  test: {seed: 1000, frames: 20}
  # target rig of the adaptation study (pipeline.adapt.stage): study.target_rig (the panoptic
  # preset), unseen seeds; target_adapt is read without labels, target_test is its labelled test split
  # five 20-frame sequences (~400 persons, ~20 bodies): adapted on one (80 persons) the network fit
  # those persons and lost on the test persons, and one 100-frame sequence (400 persons, the same
  # 4 bodies) gained little; unlabelled sequences are cheap (docs/adapt.md, "How much target data")
  target_adapt: {seed: 2000, frames: 20, rig: "${study.target_rig}", images: false}
  target_adapt_01: {seed: 2001, frames: 20, rig: "${study.target_rig}", images: false}
  target_adapt_02: {seed: 2002, frames: 20, rig: "${study.target_rig}", images: false}
  target_adapt_03: {seed: 2003, frames: 20, rig: "${study.target_rig}", images: false}
  target_adapt_04: {seed: 2004, frames: 20, rig: "${study.target_rig}", images: false}
  target_test: {seed: 3000, frames: 20, rig: "${study.target_rig}", images: false}
  # labelled training splits of the target rig (seeds 5, 6): the in-rig panoptic row of the pose table,
  # which is also the adaptation study's supervised oracle (pose_runs.panoptic); the panoptic rig has ~4
  # persons a frame, so one 60-frame sequence gives only 228 (measured, docs/pose.md: fused 32.8 mm on
  # one, 28.5 on two)
  target_train: {seed: 5, frames: 60, rig: "${study.target_rig}", images: false}
  target_train_01: {seed: 6, frames: 60, rig: "${study.target_rig}", images: false}

# The default study must finish in ~20 minutes on 2 CPU cores: the detector sees 300 frames
# (train + train_01..04) for 8 epochs (600 steps) and its box refiner their 3,000 persons for 16
# epochs (~750 steps); the documented long run: 600 frames x 40 epochs (docs/detection.md).
detect:
  epochs: 8
  refiner:
    epochs: 16

# Pose pretraining and evaluation (pipeline.pose.stage.PoseStageConfig; the network and cube come
# from the `model` group). Sized for the ~20-minute CPU budget of the default study. The other
# keys (variants, augmentation, batch size, lr schedule, ...) are the dataclasses' defaults.
pose:
  train:
    epochs: 12           # 600 optimiser steps: batched torch encoding made them ~4x cheaper (session 5)
  # max_train_persons (400) drawn from all five basketball sequences (3,000 persons, 50 avatars):
  # more bodies at the same number of steps
  train_data: ["${paths.sim}/train", "${paths.sim}/train_01", "${paths.sim}/train_02", "${paths.sim}/train_03",
               "${paths.sim}/train_04"]
  test_data: ${paths.sim}/test
  out_dir: ${paths.pose}
  metrics: ${paths.metrics}/pose.json
  per_joint_csv: ${paths.metrics}/pose_per_joint.csv
  # evaluate: test-time views averaged per person (rotations about z + sub-voxel shifts,
  # pipeline/pose/predict.py); 1 = one forward pass. Metrics keep the one-view MPJPE beside it.
  tta_views: 8
  # evaluation crops: the detect_train stage's PointPillars ("" = ground-truth boxes + box_jitter)
  detector_checkpoint: ${paths.detect}/pointpillars.pt
  torch_threads: 2                 # pinned: training results differ between thread counts
  # Unsupervised adaptation to a target rig (pipeline.adapt.stage; DESIGN.md section 7):
  # L = w2d L2D + w3d 1(H_max < lambda) L3D + wprior Lprior on the unlabelled target split.
  adapt:
    # unlabelled adaptation splits (read with labels=False)
    target_data: ["${paths.sim}/target_adapt", "${paths.sim}/target_adapt_01", "${paths.sim}/target_adapt_02",
                  "${paths.sim}/target_adapt_03", "${paths.sim}/target_adapt_04"]
    test_data: ${paths.sim}/target_test      # labelled test split of the same rig
    out_dir: ${paths.adapt}
    metrics: ${paths.metrics}/adapt.json
    oracle_dir: ${paths.pose_panoptic}   # the supervised oracle: the in-rig run pose_runs.panoptic

# Further runs of the pose stage (`python -m pipeline.pose.stage pretrain|evaluate --run NAME`):
# each is the `pose` section above with these keys replaced (nested sections key by key).
pose_runs:
  # the panoptic rig trained and tested in-rig (its own labelled split; test = the adaptation
  # study's target test split): the second in-rig row, and the adaptation's supervised oracle.
  # Fine-tuned from the basketball run (the adaptation's starting point: the oracle is the same
  # start with the target's labels instead of none): 4 epochs at lr 3e-4 give fused 29.2 mm where
  # 12 epochs from scratch gave 32.2, in a third of the time (docs/pose.md)
  panoptic:
    init_dir: ${paths.pose}
    train: {epochs: 4, lr: 0.0003}
    train_data: ["${paths.sim}/target_train", "${paths.sim}/target_train_01"]
    test_data: ${paths.sim}/target_test
    out_dir: ${paths.pose_panoptic}
    metrics: ${paths.metrics}/pose_panoptic.json
    per_joint_csv: ${paths.metrics}/pose_panoptic_per_joint.csv
  # Experiment "pretrain on randomised rigs" (experiments/random_rigs/dvc.yaml, not part of the
  # default `dvc repro`): the same networks trained only on random_rig_splits (a new rig per
  # sequence, none of them a preset), tested on rigs they never saw
  random_rigs:
    variants: [fused, camera_only]
    train_data: ["${paths.sim_random}/random_00", "${paths.sim_random}/random_01", "${paths.sim_random}/random_02",
                 "${paths.sim_random}/random_03", "${paths.sim_random}/random_04", "${paths.sim_random}/random_05",
                 "${paths.sim_random}/random_06", "${paths.sim_random}/random_07"]
    max_train_persons: 960
    train: {epochs: 6}
    test_data: ${paths.sim}/target_test
    out_dir: ${paths.pose_random_rigs}
    metrics: ${paths.metrics}/pose_random_rigs_panoptic.json
    per_joint_csv: ${paths.metrics}/pose_random_rigs_panoptic_per_joint.csv
  random_rigs_on_basketball:        # the same checkpoints, tested on the basketball test split
    variants: [fused, camera_only]
    test_data: ${paths.sim}/test
    out_dir: ${paths.pose_random_rigs}
    metrics: ${paths.metrics}/pose_random_rigs_basketball.json
    per_joint_csv: ${paths.metrics}/pose_random_rigs_basketball_per_joint.csv
  # Experiment "randomised-rig pretraining + adaptation" (experiments/random_rigs/dvc.yaml, not
  # part of the default `dvc repro`): the random_rigs networks adapted to the panoptic rig with the
  # study's pose.adapt (same target sequences, test split and oracle), into their own folder
  adapt_random_rigs_to_panoptic:
    variants: [fused, camera_only]
    out_dir: ${paths.pose_random_rigs}
    adapt:
      out_dir: ${paths.adapt}_random_rigs
      metrics: ${paths.metrics}/adapt_random_rigs.json
  # Experiment "adaptation the other way round" (experiments/adapt_reverse/dvc.yaml, not part of
  # the default `dvc repro`; `python -m pipeline.adapt.stage adapt|evaluate --run NAME`): panoptic
  # in-rig networks adapted to the basketball rig from a basketball sequence read without labels,
  # tested on the basketball test split; the oracle is the basketball in-rig run (the default
  # study's pretrain). Its networks are trained on panoptic only, from scratch (the study's
  # pose_runs.panoptic starts from the basketball weights, which would leak the target's labels)
  panoptic_scratch:
    train_data: ["${paths.sim}/target_train", "${paths.sim}/target_train_01"]
    test_data: ${paths.sim}/target_test
    out_dir: ${paths.pose_panoptic}_scratch
    metrics: ${paths.metrics}/pose_panoptic_scratch.json
    per_joint_csv: ${paths.metrics}/pose_panoptic_scratch_per_joint.csv
  adapt_to_basketball:
    out_dir: ${paths.pose_panoptic}_scratch
    adapt:
      # four basketball sequences read without labels (40 bodies; the forward study's lesson: more
      # bodies, not more frames of the same ones), 400 of their 2,400 persons (CPU budget, as
      # many as the forward study adapts on)
      target_data: ["${paths.sim}/train_01", "${paths.sim}/train_02", "${paths.sim}/train_03", "${paths.sim}/train_04"]
      max_persons: 400
      test_data: ${paths.sim}/test
      out_dir: ${paths.adapt}_basketball
      metrics: ${paths.metrics}/adapt_basketball.json
      oracle_dir: ${paths.pose}
      gt_boxes: all                      # the second figure for both variants (not in the study's budget)

# The random-rig experiment's sequences (python -m sim.stage --section random_rig_splits): rig=random
# draws each sequence's own node count, layout, cameras and LiDAR models from its seed
random_rig_splits:
  random_00: {seed: 100, frames: 30, rig: random, images: false}
  random_01: {seed: 101, frames: 30, rig: random, images: false}
  random_02: {seed: 102, frames: 30, rig: random, images: false}
  random_03: {seed: 103, frames: 30, rig: random, images: false}
  random_04: {seed: 104, frames: 30, rig: random, images: false}
  random_05: {seed: 105, frames: 30, rig: random, images: false}
  random_06: {seed: 106, frames: 30, rig: random, images: false}
  random_07: {seed: 107, frames: 30, rig: random, images: false}

# The cross-rig detection experiment's sequences (experiments/detect_rigs/dvc.yaml, issue 14; not
# part of the default `dvc repro`): one short test sequence per rig preset and three randomised
# rigs, all with seeds no training split uses; random_901/902 also carry static clutter (benches,
# operating-room equipment: people-sized negatives). `python -m pipeline.detect.rigs` scores both
# detectors, with and without the static-background model, on each of them.
detect_rig_splits:
  basketball: {seed: 910, frames: 15, rig: basketball, images: false}
  panoptic: {seed: 911, frames: 15, rig: panoptic, images: false}
  mvor: {seed: 912, frames: 15, rig: mvor, images: false}
  heterogeneous: {seed: 913, frames: 15, rig: heterogeneous, images: false}
  random_900: {seed: 900, frames: 15, rig: random, images: false}
  random_901: {seed: 901, frames: 15, rig: random, images: false, set: {rig.props: [benches, equipment]}}
  random_902: {seed: 902, frames: 15, rig: random, images: false, set: {rig.props: [benches, equipment]}}

# Training data for detection across rigs (experiments/detect_rigs/dvc.yaml, issue 14 part 1; not
# part of the default `dvc repro`): the four presets and six randomised rigs, seeds 1400-1411 (no
# other section uses them; the test rigs are detect_rig_splits' 900-902 / 910-913), about half
# with seeded static clutter (rig.clutter: walls, poles, benches, chairs, hoops, cabinets around
# the walking area, sim/clutter.py). 30 frames each (360 in all): more rigs, fewer frames per rig.
# `python -m sim.stage --params params.yaml --section detect_train_rig_splits --out-root <paths.sim_detect_train_rigs>`
detect_train_rig_splits:
  basketball_a: {seed: 1400, frames: 30, rig: basketball, images: false}
  basketball_b: {seed: 1401, frames: 30, rig: basketball, images: false, set: {rig.clutter.count: 12}}
  panoptic_a: {seed: 1402, frames: 30, rig: panoptic, images: false}
  panoptic_b: {seed: 1403, frames: 30, rig: panoptic, images: false, set: {rig.clutter.count: 10}}
  heterogeneous: {seed: 1404, frames: 30, rig: heterogeneous, images: false, set: {rig.clutter.count: 10}}
  mvor: {seed: 1405, frames: 30, rig: mvor, images: false}
  random_1406: {seed: 1406, frames: 30, rig: random, images: false, set: {rig.clutter.count: 10}}
  random_1407: {seed: 1407, frames: 30, rig: random, images: false}
  random_1408: {seed: 1408, frames: 30, rig: random, images: false, set: {rig.clutter.count: 10, rig.props: [benches, equipment]}}
  random_1409: {seed: 1409, frames: 30, rig: random, images: false}
  random_1410: {seed: 1410, frames: 30, rig: random, images: false, set: {rig.clutter.count: 10}}
  random_1411: {seed: 1411, frames: 30, rig: random, images: false, set: {rig.clutter.count: 6, rig.props: [walls]}}
