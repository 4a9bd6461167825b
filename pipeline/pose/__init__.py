"""The volumetric LiDAR + camera pose estimator (LiCamPose, DESIGN.md section 7).

volume.py      cube grid, LiDAR occupancy, back-projected 2D heatmaps
nets.py        paper (three V2V) and fast networks, MODELS, PoseModelConfig
softargmax.py  soft-argmax read-out with per-joint entropy
estimator.py   PoseEstimator = network + cube + read-out
samples.py     PersonSample interface, encoding, frame adapters, synthetic samples
train.py       supervised training (augmentation, checkpoints, resume, DDP)
infer.py       inference API and CLI
stage.py       DVC stage entry points (pretrain, evaluate)
bench.py       speed figures
"""
