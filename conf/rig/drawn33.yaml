# The randomised rig of seed 33 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 33): two nodes,
# a 32-channel spinning LiDAR with a 640x480 camera and a Mid-40 with a 2048x1536 one, both lenses
# distorted; a joint is seen in 1.7 views on average (docs/adapt.md, "How many views").
defaults:
  - random
  - _self_
name: drawn33
random:
  rig_seed: 33
