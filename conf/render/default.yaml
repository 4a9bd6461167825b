# Camera images (pyrender offscreen). enabled=false writes no images (labels are unaffected).
enabled: true
backend: egl
scale: 0.25
width: null
height: null
ambient: 0.35
light_intensity: 3.0
background: [0.0, 0.0, 0.0]
znear: 0.05
zfar: 500.0
distortion: true
antialias: false
