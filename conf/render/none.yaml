# No camera images: LiDAR, labels and simulated 2D detections only (fastest).
enabled: false
