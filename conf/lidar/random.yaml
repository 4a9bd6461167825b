# Uniform random directions over a rectangular FOV (the paper's supplementary comparison).
model: random
vertical_fov_deg: [-19.2, 19.2]
horizontal_fov_deg: 98.4
rate_hz: 300000
integration_s: 0.1
