# The default config: `python -m sim` writes a dataset of the basketball rig; `dvc repro` runs the
# study (params.yaml is the composition of this file: regenerate it with `python -m sim.params`).
defaults:
  - lidar: mid100         # before rig: a rig preset may pick its LiDAR model (override /lidar)
  - rig: basketball
  - avatars: default
  - motion: library
  - render: default
  - labels: default
  - output: default
  - detector: pointpillars   # -> section `detect` (pipeline/detect, docs/detection.md)
  - _self_

seed: 0
frames: 20
fps: 10.0
out: data/sim/${rig.name}_s${seed}
raycaster: open3d        # ray casting backend: open3d (default, fastest measured) | embree
lidar_sampling: raycast  # raycast (rays from each LiDAR) | depth_image (the paper's: rosette samples of a depth image)
raycast_faces: 4000      # triangles of each body's ray-casting proxy (0 = the full 27,420-face mesh)

# What the DVC `simulate` stage writes (data/sim/<split>); the test split uses unseen seeds, so
# unseen avatars and motion.
splits:
  train: {seed: 0, frames: 60}
  test: {seed: 1000, frames: 20}

# The default study must finish in ~20 minutes on 2 CPU cores: fewer detector epochs than the
# documented full run (`detect.epochs=60`, docs/detection.md).
detect:
  epochs: 12
