# A random rig, drawn per sequence from its seed (sim/rigs/random_rig.py; docs/configs.md): each
# split / seed gets its own node count, layout, cameras and LiDAR models, from the ranges below.
# `python -m sim.preview --layout rig=random seed=3` draws one (bird's-eye view).
name: random
bounds: [-4.0, 4.0, -4.0, 4.0]   # the capture area people move in (m)
num_people: 4
props: []
random:
  nodes: [2, 6]                  # node count, inclusive
  distance_m: [1.0, 6.0]         # how far beyond the area's edge a node stands
  height_m: [0.8, 4.0]           # camera height
  target_height_m: [0.5, 1.3]    # height of the point a node aims at ...
  target_spread: 0.5             # ... within this fraction of the area around its centre
  hfov_deg: [45.0, 100.0]        # horizontal field of view: fx = fy = (W / 2) / tan(hfov / 2)
  resolutions: [[640, 480], [1280, 720], [1920, 1080], [2048, 1536]]
  principal_jitter: 0.02         # principal point: image centre +- this fraction of the size
  distortion_prob: 0.5           # chance a camera has lens distortion (k3 = 0; monotonic lenses only)
  k1: [-0.3, 0.1]
  k2: [-0.05, 0.1]
  p: [-0.001, 0.001]             # p1, p2
  lidar_models: {mid40: 1.0, mid100: 1.0, multiline: 1.0}   # weights; `none: w` for camera-only nodes
  seed_offset: 0                 # another rig for the same sequence seed
  rig_seed: null                 # set: every sequence draws this seed's rig (one rig for all splits)
