# Spinning multi-line LiDAR (Velodyne-like).
model: multiline
channels: 32
vertical_fov_deg: [-25.0, 15.0]
horizontal_fov_deg: 360.0
horizontal_resolution_deg: 0.2
integration_s: 0.1
