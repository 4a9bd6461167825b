# @package _global_
# The documented long pose run (issue 4's accuracy target: <= 2 h on 2 CPU cores). Use:
#   scripts/pose_long.sh      (composes params_pose_long.yaml, simulates, pretrains, evaluates)
# More and more varied training data than the default study: ten sequences (seeds 0-9, so 100
# different avatars) of 60 frames = 6,000 persons; test: 40 frames of the unseen seed 1000.
# No camera images: the pose network reads LiDAR and 2D detections only.
defaults:
  - override /render: none

splits:
  train: {seed: 0, frames: 60}
  train_01: {seed: 1, frames: 60}
  train_02: {seed: 2, frames: 60}
  train_03: {seed: 3, frames: 60}
  train_04: {seed: 4, frames: 60}
  train_05: {seed: 5, frames: 60}
  train_06: {seed: 6, frames: 60}
  train_07: {seed: 7, frames: 60}
  train_08: {seed: 8, frames: 60}
  train_09: {seed: 9, frames: 60}
  test: {seed: 1000, frames: 40}

paths:
  sim_long: data/sim_long      # this run's splits (scripts/pose_long.sh, scripts/detect_long.sh simulate them)
  pose_long: data/pose_long

pose:
  train_data: ["${paths.sim_long}/train", "${paths.sim_long}/train_01", "${paths.sim_long}/train_02",
               "${paths.sim_long}/train_03", "${paths.sim_long}/train_04", "${paths.sim_long}/train_05",
               "${paths.sim_long}/train_06", "${paths.sim_long}/train_07", "${paths.sim_long}/train_08",
               "${paths.sim_long}/train_09"]
  test_data: ${paths.sim_long}/test
  out_dir: ${paths.pose_long}
  metrics: ${paths.metrics}/pose_long.json
  per_joint_csv: ${paths.metrics}/pose_long_per_joint.csv
  max_train_persons: 100000
  max_test_persons: 1000
  train:
    epochs: 5
    num_workers: 1       # input encoding in a worker process, overlapping the training step
