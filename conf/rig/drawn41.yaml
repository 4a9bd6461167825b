# The randomised rig of seed 41 (conf/rig/random.yaml's ranges, rig.random.rig_seed: 41): five nodes,
# two spinning LiDARs, two Mid-40s and a Mid-100, cameras 1280x720 to 2048x1536 (three distorted);
# a joint is seen in 4.5 views on average (docs/adapt.md, "How many views").
defaults:
  - random
  - _self_
name: drawn41
random:
  rig_seed: 41
