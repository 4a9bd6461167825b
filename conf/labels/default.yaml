# Simulated 2D detections (the stand-in for ViTPose/HRNet) and label settings.
det2d_sigma_px: 4.0            # Gaussian pixel noise at 1000 px focal length and 10 m (scales with image size of the person)
det2d_outlier_prob: 0.02       # a joint lands far away (confidence stays plausible)
det2d_swap_prob: 0.03          # per person-view: left/right labels swapped
det2d_miss_occluded_prob: 0.5  # an occluded joint is missed (score 0, NaN position)
det2d_miss_prob: 0.01          # any joint missed at random
occlusion_tolerance_m: 0.05    # a hit this close before the joint still counts as visible
box_margin_m: 0.0              # 3D boxes are the tight yawed box of the body surface plus this margin
