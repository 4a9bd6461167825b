# The randomised rig of seed 24 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 24): five nodes
# (two Mid-40s, a Mid-100, two spinning LiDARs; three 640x480 cameras) (docs/adapt.md, "How many views").
defaults:
  - random
  - _self_
name: drawn24
random:
  rig_seed: 24
