# The randomised rig of seed 36 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 36): four nodes,
# three Mid-40s and a Mid-100, 1280x720 cameras (one distorted); a joint is seen in 3.9 views on
# average (docs/adapt.md, "How many views").
defaults:
  - random
  - _self_
name: drawn36
random:
  rig_seed: 36
