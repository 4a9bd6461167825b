# Livox Mid-40: 38.4 deg circular FOV, non-repetitive rosette, 100,000 points/s.
# Keys of this model only (sim.lidar.Mid40Config); a rig node may pick another model (docs/configs.md).
model: mid40
integration_s: 0.1
rate_hz: null          # null = 100,000 points/s
fov_deg: 38.4
rosette_k: 3.825
rosette_step_rad: 0.0017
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
