# No camera images: LiDAR, labels and simulated 2D detections only (fastest).
enabled: false
backend: egl
scale: 1.0
width: null
height: null
ambient: 0.35
light_intensity: 3.0
background: [0.0, 0.0, 0.0]
znear: 0.05
zfar: 500.0
distortion: true
antialias: false
