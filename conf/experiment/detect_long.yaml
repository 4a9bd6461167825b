# @package _global_
# The long detection run (issue 3's AP70 target): PointPillars trained on the ten sequences of the
# long pose run (seeds 0-9 x 60 frames = 600 frames, 100 avatars; the same data/sim_long shards,
# so the two long runs share their simulation), evaluated on the default study's basketball test
# split (data/sim/test: unseen seed and avatars). Use: scripts/detect_long.sh (after ./run.sh repro).
defaults:
  - pose_long

detect:
  epochs: 40            # x 150 steps (600 frames, batch 4): 6,000 steps, 13x the default study's
                        # 30 epochs x 15; one-cycle LR over the whole run
  refiner:
    epochs: 20          # x 94 steps (6,000 persons, batch 64)
