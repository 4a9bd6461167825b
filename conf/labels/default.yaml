# Simulated 2D detections (the stand-in for ViTPose/HRNet) and label settings: every key at its
# default (conf/defaults/labels.yaml, generated from sim.config.LabelConfig). det2d_sigma_px (2.7)
# and det2d_miss_prob (0.001) are refitted to the embedded 2D estimator on rendered frames
# (render.scale=1.0, docs/pose.md): visible-joint inlier RMS 2.56 px against the noise model's
# 3.84 px at sigma 4.0.
