# Simulated 2D detections (the stand-in for ViTPose/HRNet) and label settings.
# sigma and miss_prob refitted to the embedded 2D estimator on rendered frames (render.scale=1.0,
# docs/pose.md): visible-joint inlier RMS 2.56 px against the noise model's 3.84 px at sigma 4.0
det2d_sigma_px: 2.7
det2d_outlier_prob: 0.02
det2d_swap_prob: 0.03
det2d_miss_occluded_prob: 0.5
det2d_miss_prob: 0.001
# false 2D detections per view and frame (Poisson mean) in the unordered per-view lists
det2d_false_positive_rate: 0.2
occlusion_tolerance_m: 0.05
# noise_model (what the simulator writes) | estimator (python -m pipeline.pose2d.fill made the copy)
det2d_source: noise_model
box_margin_m: 0.0
