# @package detect
# Clustering baseline as the default method (same DetectorConfig; `cluster` holds its settings). Composed under `detect`.
method: cluster
x_range: [-18.0, 18.0]
y_range: [-9.6, 9.6]
z_range: [-0.3, 2.7]
pillar_size: 0.16
ground_cut: 0.15
use_intensity: false
ground_ransac_iters: 64
ground_ransac_threshold: 0.05
pfn_channels: 32
backbone_channels: [32, 64]
head_channels: 32
score_threshold: 0.3
nms_iou: 0.1
max_detections: 64
refine_boxes: true          # point-based refinement of centre, l/w and height
refine_margin: 0.06         # m added to the refined l and w (chosen on the train split)
seed: 0
epochs: 60
batch_size: 4
lr: 0.002
weight_decay: 0.0001
heatmap_sigma: 1.0
num_threads: 2                # torch threads in training, pinned: results differ between thread counts
aug_rotation: 3.14159265
aug_flip: true
aug_scale: [0.95, 1.05]
aug_point_dropout: 0.1
aug_copy_paste: 4
cluster:
  ground_threshold: 0.12
  cluster_radius: 0.25
  body_min_height: 0.6
  min_points: 15
  min_height: 0.9
  max_height: 2.4
  min_footprint: 0.15
  max_footprint: 1.5
  max_bottom: 0.6
  box_margin: 0.05
refiner:                    # second-stage PointNet box refinement (pipeline/detect/refine_net.py)
  enabled: true
  epochs: 80
  batch_size: 64
  lr: 0.002
  width: 64
  num_points: 256
  crop_margin: 0.25
  min_points: 5
  refine_height: true
  passes: 2                 # inference passes, each refining the last (docs/detection.md)
  views: 2                  # inference: each box also read turned by 180 deg, the two averaged
  center_sigma: 0.06        # training proposals: ground truth + detector-like errors
  yaw_sigma: 0.3
  yaw_uniform: 0.2
  size_sigma: 0.12
  point_dropout: 0.4
background:                 # static-background model for sequences (pipeline/detect/background.py)
  enabled: true             # sequences only (the eval/pose/adapt stages), never a single frame
  voxel_size: 0.2           # m; occupancy voxels over x, y and height above the ground
  window: 20                # frames of history
  min_frames: 3             # history before anything is removed (a single frame: nothing)
  min_fraction: 0.5         # a voxel occupied in >= this fraction of the history is static ...
  min_extent: 2.0           # ... and removed when its connected structure spans >= 2 m in x or y
  grow: 1                   # voxels the removed structure grows by (its sparsely seen fringe)
  floor_margin: 0.2         # m; lower points (the floor) are always kept
