# Simulated 2D detections (the stand-in for ViTPose/HRNet) and label settings.
det2d_sigma_px: 4.0
det2d_outlier_prob: 0.02
det2d_swap_prob: 0.03
det2d_miss_occluded_prob: 0.5
det2d_miss_prob: 0.01
# false 2D detections per view and frame (Poisson mean) in the unordered per-view lists
det2d_false_positive_rate: 0.2
occlusion_tolerance_m: 0.05
box_margin_m: 0.0
