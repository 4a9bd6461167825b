# Uniform random directions over a rectangular FOV (the paper's supplementary comparison).
# Keys of this model only (sim.lidar.RandomLidarConfig).
model: random
integration_s: 0.1
rate_hz: 300000
vertical_fov_deg: [-19.2, 19.2]
horizontal_fov_deg: 98.4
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
