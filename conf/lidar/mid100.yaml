# Livox Mid-100: three Mid-40 rosettes side by side (98.4 x 38.4 deg, 300,000 points/s).
# Keys of this model only (sim.lidar.Mid100Config).
model: mid100
integration_s: 0.1
rate_hz: null          # null = 100,000 points/s per unit
fov_deg: 38.4
rosette_k: 3.825
rosette_step_rad: 0.0017
mid100_yaws_deg: [-30.0, 0.0, 30.0]
seed_offset: 0
noise:
  enabled: true
  range_sigma_m: 0.02
  angular_sigma_deg: 0.0
  dropout_prob: 0.01
  max_range_m: 90.0
  reference_reflectivity: 0.1
  detection_softness: 0.25
  min_range_m: 1.0
  hard_max_range_m: 260.0
  default_reflectivity: 0.5
  intensity_falloff_m: 50.0
