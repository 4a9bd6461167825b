# Livox Mid-40: 38.4 deg circular FOV, non-repetitive rosette, 100,000 points/s.
model: mid40
integration_s: 0.1
