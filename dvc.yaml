# The study. Stage commands read params.yaml (the composition of conf/, kept in sync by
# `python -m sim.params`), because plain `dvc repro` does not compose Hydra configs.
stages:
  simulate:
    cmd: python -m sim.stage --params params.yaml --out-root data/sim
    deps:
      - sim
      - conf
    params:
      - seed
      - fps
      - raycaster
      - raycast_faces
      - lidar_sampling
      - splits
      - rig
      - lidar
      - avatars
      - motion
      - render
      - labels
      - output.shard_frames
    outs:
      - data/sim/train
      - data/sim/test
