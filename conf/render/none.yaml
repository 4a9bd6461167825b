# No camera images: LiDAR, labels and simulated 2D detections only (fastest). Over the generated
# defaults (conf/defaults/render.yaml: sim.render.RenderConfig).
enabled: false
