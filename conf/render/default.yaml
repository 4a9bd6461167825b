# Camera images (pyrender offscreen). enabled=false writes no images (labels are unaffected).
enabled: true
backend: egl          # egl | osmesa
scale: 0.25           # stored images = calibrated resolution x scale (512 x 384 for the basketball rig)
width: null           # or a fixed output width (height follows the aspect ratio)
ambient: 0.35
light_intensity: 3.0
distortion: true      # apply the lens distortion by remapping the pinhole render
antialias: false
