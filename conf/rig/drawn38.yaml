# The randomised rig of seed 38 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 38): three nodes,
# a Mid-100, a 32-channel spinning LiDAR and a Mid-40, cameras 1280x720 to 1920x1080 (two distorted);
# a joint is seen in 2.6 views on average (docs/adapt.md, "How many views").
defaults:
  - random
  - _self_
name: drawn38
random:
  rig_seed: 38
