# The randomised rig of seed 7 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 7), one rig for
# every split: six nodes, three Mid-40s and three Mid-100s, cameras from 640x480 to 2048x1536, on an
# 8 x 8 m area. A target rig the study was measured on (docs/adapt.md, "Another target rig").
defaults:
  - random
  - _self_
name: drawn7
random:
  rig_seed: 7
