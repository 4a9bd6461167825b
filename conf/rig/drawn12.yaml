# The randomised rig of seed 12 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 12): three
# nodes, all Mid-40s, distorted lenses, two of the cameras 640x480; a joint is seen in 2.6 views on
# average (docs/adapt.md, "How many views").
defaults:
  - random
  - _self_
name: drawn12
random:
  rig_seed: 12
