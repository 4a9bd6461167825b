# Livox Mid-100: three Mid-40 rosettes side by side (98.4 x 38.4 deg, 300,000 points/s).
model: mid100
integration_s: 0.1
