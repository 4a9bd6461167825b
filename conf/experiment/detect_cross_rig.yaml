# @package _global_
# Cross-rig detection (issue 3): PointPillars trained on the panoptic rig (5 Mid-40 around a
# 5 x 5 m stage, 4 people), evaluated on the basketball rig's test split of the default study.
# Use: scripts/detect_cross_rig.sh (after ./run.sh repro). No camera images (detection reads
# LiDAR only). The panoptic test split is written too: the in-rig reference.
defaults:
  - override /rig: panoptic
  - override /render: none

detect:
  x_range: [-5.12, 5.12]   # the stage (the basketball evaluation uses the default study's range)
  y_range: [-5.12, 5.12]
