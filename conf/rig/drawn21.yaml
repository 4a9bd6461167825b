# The randomised rig of seed 21 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 21): two nodes,
# 32-channel spinning LiDARs, 1280x720 distorted cameras (docs/adapt.md, "How many views").
defaults:
  - random
  - _self_
name: drawn21
random:
  rig_seed: 21
