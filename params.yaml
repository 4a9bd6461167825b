lidar:
  model: mid100
  integration_s: 0.1
  rate_hz: null
  fov_deg: 38.4
  rosette_k: 3.825
  rosette_step_rad: 0.0017
  mid100_yaws_deg:
  - -30.0
  - 0.0
  - 30.0
  seed_offset: 0
  noise:
    enabled: true
    range_sigma_m: 0.02
    angular_sigma_deg: 0.0
    dropout_prob: 0.01
    max_range_m: 90.0
    reference_reflectivity: 0.1
    detection_softness: 0.25
    min_range_m: 1.0
    hard_max_range_m: 260.0
    default_reflectivity: 0.5
    intensity_falloff_m: 50.0
rig:
  name: basketball
  bounds:
  - -14.0
  - 14.0
  - -7.5
  - 7.5
  num_people: 10
  props:
  - hoop
  - benches
  nodes:
  - name: node0
    position:
    - -16.0
    - 9.0
    - 1.5
    target:
    - 0.0
    - 0.0
    - 0.8
  - name: node1
    position:
    - 16.0
    - 9.0
    - 1.5
    target:
    - 0.0
    - 0.0
    - 0.8
  - name: node2
    position:
    - 16.0
    - -9.0
    - 1.5
    target:
    - 0.0
    - 0.0
    - 0.8
  - name: node3
    position:
    - -16.0
    - -9.0
    - 1.5
    target:
    - 0.0
    - 0.0
    - 0.8
  camera:
    width: 2048
    height: 1536
    fx: 1207.0
    fy: 1207.0
    dist:
    - -0.1
    - 0.094
    - 0.0
    - 0.0
    - -0.017
avatars:
  adult_age_years:
  - 18.0
  - 75.0
  child_age_years:
  - 6.0
  - 17.0
  child_fraction: 0.1
  female_fraction: 0.5
  height_variety: 1.0
  weight_range:
  - 0.3
  - 0.8
  muscle_range:
  - 0.3
  - 0.8
  proportions_range:
  - 0.3
  - 0.7
  skin_tones:
  - - 0.96
    - 0.8
    - 0.69
  - - 0.88
    - 0.67
    - 0.52
  - - 0.76
    - 0.57
    - 0.42
  - - 0.55
    - 0.38
    - 0.26
  - - 0.36
    - 0.24
    - 0.16
motion:
  source: library
  amass_files: []
  action_weights:
    walk: 3.0
    run: 2.0
    dribble: 2.0
    idle: 1.0
    turn: 0.5
    jump: 0.5
    shoot: 0.7
    defend: 1.0
    wave: 0.3
    reach: 0.3
    squat: 0.2
  walk_speed:
  - 0.9
  - 1.6
  run_speed:
  - 2.5
  - 4.0
  dribble_speed:
  - 1.0
  - 2.5
  action_duration:
  - 3.0
  - 8.0
  blend_time: 0.5
  amass_pelvis_height: 0.93
render:
  enabled: true
  backend: egl
  scale: 0.25
  width: null
  height: null
  ambient: 0.35
  light_intensity: 3.0
  background:
  - 0.0
  - 0.0
  - 0.0
  znear: 0.05
  zfar: 500.0
  distortion: true
  antialias: false
labels:
  det2d_sigma_px: 2.7
  det2d_outlier_prob: 0.02
  det2d_swap_prob: 0.03
  det2d_miss_occluded_prob: 0.5
  det2d_miss_prob: 0.001
  det2d_false_positive_rate: 0.2
  occlusion_tolerance_m: 0.05
  box_margin_m: 0.0
  det2d_source: noise_model
output:
  shard_frames: 10
  workers: 1
  progress: true
detect:
  method: pointpillars
  x_range:
  - -18.0
  - 18.0
  y_range:
  - -9.6
  - 9.6
  z_range:
  - -0.3
  - 2.7
  pillar_size: 0.16
  ground_cut: 0.15
  use_intensity: false
  density_features: count
  ground_ransac_iters: 64
  ground_ransac_threshold: 0.05
  pfn_channels: 32
  backbone_channels:
  - 32
  - 64
  head_channels: 32
  score_threshold: 0.3
  nms_iou: 0.1
  max_detections: 64
  refine_boxes: true
  refine_margin: 0.06
  seed: 0
  epochs: 8
  batch_size: 4
  lr: 0.002
  weight_decay: 0.0001
  heatmap_sigma: 1.0
  num_threads: 2
  aug_rotation: 3.14159265
  aug_flip: true
  aug_scale:
  - 0.95
  - 1.05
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
  refiner:
    enabled: true
    epochs: 16
    batch_size: 64
    lr: 0.002
    width: 64
    num_points: 256
    crop_margin: 0.25
    crop_top: null
    split_neighbours: false
    min_points: 5
    refine_height: true
    passes: 2
    views: 2
    center_sigma: 0.06
    yaw_sigma: 0.3
    yaw_uniform: 0.2
    size_sigma: 0.12
    point_dropout: 0.4
  background:
    enabled: true
    voxel_size: 0.2
    window: 20
    min_frames: 3
    min_fraction: 0.5
    floor_margin: 0.2
    min_extent: 2.0
    grow: 1
  support:
    enabled: true
    min_points: 5
    leg_band:
    - 0.3
    - 1.0
    leg_min_points: 10
    min_leg_width: 0.12
    margin: 0.05
pose:
  model: fast
  width: 16
  beta: 100.0
  variants:
  - fused
  - lidar_only
  - camera_only
  cube:
    edge: 2.0
    grid: 32
    heatmap_scale: 0.25
    sigma: 2.0
    sigma_m: 0.08
    lidar_features: coords
    orient: facing
    orient_jitter: 30.0
  train:
    epochs: 12
    batch_size: 8
    lr: 0.001
    seed: 0
    num_workers: 0
    progress: true
    lr_schedule: cosine
    lr_min_factor: 0.05
  augment:
    enabled: true
    center_jitter: 0.05
    rotate_z: 180.0
    point_dropout: 0.3
    point_noise: 0.01
    det_noise_px: 2.0
    keypoint_drop: 0.05
    view_drop: 0.15
    no_camera: 0.05
    no_lidar: 0.05
  train_data:
  - data/sim/train
  - data/sim/train_01
  - data/sim/train_02
  - data/sim/train_03
  - data/sim/train_04
  test_data: data/sim/test
  out_dir: data/pose
  metrics: metrics/pose.json
  per_joint_csv: metrics/pose_per_joint.csv
  max_train_persons: 400
  max_test_persons: 400
  box_jitter: 0.05
  detector_checkpoint: data/detect/pointpillars.pt
  detector_match_m: 0.5
  crop_enlarge: 0.2
  tta_views: 8
  torch_threads: 2
  init_dir: ''
  adapt:
    target_data:
    - data/sim/target_adapt
    - data/sim/target_adapt_01
    - data/sim/target_adapt_02
    - data/sim/target_adapt_03
    - data/sim/target_adapt_04
    test_data: data/sim/target_test
    variants:
    - fused
    - camera_only
    out_dir: data/adapt
    metrics: metrics/adapt.json
    epochs: 4
    batch_size: 8
    lr: 0.0003
    lr_schedule: cosine
    lr_min_factor: 0.05
    seed: 0
    progress: true
    terms:
    - 2d
    - 3d
    - prior
    loss:
      w2d: 0.02
      w3d: 1.0
      wprior: 10.0
      entropy_lambda: 6.0
      bone_min: 0.05
      bone_max: 0.7
    augment: true
    heldout_fraction: 0.25
    heldout_cap: 0.05
    select: heldout
    mix_alphas:
    - 0.25
    - 0.5
    - 0.75
    association:
      max_cost: 0.25
      min_points: 5
      max_anchors: 256
      min_keypoints: 4
      refine_passes: 2
      place_by_skeleton: true
      place_margin_m: 0.05
    min_points: 1
    max_persons: 400
    max_test_persons: 400
    oracle_dir: data/pose_panoptic
    gt_boxes: first
paths:
  sim: data/sim
  detect: data/detect
  pose: data/pose
  pose_panoptic: data/pose_panoptic
  adapt: data/adapt
  metrics: metrics
  sim_random: data/sim_random
  pose_random_rigs: data/pose_random_rigs
  sim_detect_rigs: data/sim_detect_rigs
  sim_detect_train_rigs: data/sim_detect_train_rigs
  detect_multirig: data/detect_multirig
seed: 0
frames: 20
fps: 10.0
out: data/sim/basketball_s0
raycaster: open3d
lidar_sampling: raycast
raycast_faces: 4000
study:
  target_rig: panoptic
splits:
  train:
    seed: 0
    frames: 60
  train_01:
    seed: 1
    frames: 60
    images: false
  train_02:
    seed: 2
    frames: 60
    images: false
  train_03:
    seed: 3
    frames: 60
    images: false
  train_04:
    seed: 4
    frames: 60
    images: false
  test:
    seed: 1000
    frames: 20
  target_adapt:
    seed: 2000
    frames: 20
    rig: panoptic
    images: false
  target_adapt_01:
    seed: 2001
    frames: 20
    rig: panoptic
    images: false
  target_adapt_02:
    seed: 2002
    frames: 20
    rig: panoptic
    images: false
  target_adapt_03:
    seed: 2003
    frames: 20
    rig: panoptic
    images: false
  target_adapt_04:
    seed: 2004
    frames: 20
    rig: panoptic
    images: false
  target_test:
    seed: 3000
    frames: 20
    rig: panoptic
    images: false
  target_train:
    seed: 5
    frames: 60
    rig: panoptic
    images: false
  target_train_01:
    seed: 6
    frames: 60
    rig: panoptic
    images: false
pose_runs:
  panoptic:
    init_dir: data/pose
    train:
      epochs: 4
      lr: 0.0003
    train_data:
    - data/sim/target_train
    - data/sim/target_train_01
    test_data: data/sim/target_test
    out_dir: data/pose_panoptic
    metrics: metrics/pose_panoptic.json
    per_joint_csv: metrics/pose_panoptic_per_joint.csv
  random_rigs:
    variants:
    - fused
    - camera_only
    train_data:
    - data/sim_random/random_00
    - data/sim_random/random_01
    - data/sim_random/random_02
    - data/sim_random/random_03
    - data/sim_random/random_04
    - data/sim_random/random_05
    - data/sim_random/random_06
    - data/sim_random/random_07
    max_train_persons: 960
    train:
      epochs: 6
    test_data: data/sim/target_test
    out_dir: data/pose_random_rigs
    metrics: metrics/pose_random_rigs_panoptic.json
    per_joint_csv: metrics/pose_random_rigs_panoptic_per_joint.csv
  random_rigs_on_basketball:
    variants:
    - fused
    - camera_only
    test_data: data/sim/test
    out_dir: data/pose_random_rigs
    metrics: metrics/pose_random_rigs_basketball.json
    per_joint_csv: metrics/pose_random_rigs_basketball_per_joint.csv
  adapt_random_rigs_to_panoptic:
    variants:
    - fused
    - camera_only
    out_dir: data/pose_random_rigs
    adapt:
      out_dir: data/adapt_random_rigs
      metrics: metrics/adapt_random_rigs.json
  panoptic_scratch:
    train_data:
    - data/sim/target_train
    - data/sim/target_train_01
    test_data: data/sim/target_test
    out_dir: data/pose_panoptic_scratch
    metrics: metrics/pose_panoptic_scratch.json
    per_joint_csv: metrics/pose_panoptic_scratch_per_joint.csv
  adapt_to_basketball:
    out_dir: data/pose_panoptic_scratch
    adapt:
      target_data:
      - data/sim/train_01
      - data/sim/train_02
      - data/sim/train_03
      - data/sim/train_04
      max_persons: 400
      test_data: data/sim/test
      out_dir: data/adapt_basketball
      metrics: metrics/adapt_basketball.json
      oracle_dir: data/pose
      gt_boxes: all
random_rig_splits:
  random_00:
    seed: 100
    frames: 30
    rig: random
    images: false
  random_01:
    seed: 101
    frames: 30
    rig: random
    images: false
  random_02:
    seed: 102
    frames: 30
    rig: random
    images: false
  random_03:
    seed: 103
    frames: 30
    rig: random
    images: false
  random_04:
    seed: 104
    frames: 30
    rig: random
    images: false
  random_05:
    seed: 105
    frames: 30
    rig: random
    images: false
  random_06:
    seed: 106
    frames: 30
    rig: random
    images: false
  random_07:
    seed: 107
    frames: 30
    rig: random
    images: false
detect_rig_splits:
  basketball:
    seed: 910
    frames: 15
    rig: basketball
    images: false
  panoptic:
    seed: 911
    frames: 15
    rig: panoptic
    images: false
  mvor:
    seed: 912
    frames: 15
    rig: mvor
    images: false
  heterogeneous:
    seed: 913
    frames: 15
    rig: heterogeneous
    images: false
  random_900:
    seed: 900
    frames: 15
    rig: random
    images: false
  random_901:
    seed: 901
    frames: 15
    rig: random
    images: false
    set:
      rig.props:
      - benches
      - equipment
  random_902:
    seed: 902
    frames: 15
    rig: random
    images: false
    set:
      rig.props:
      - benches
      - equipment
detect_train_rig_splits:
  basketball_a:
    seed: 1400
    frames: 30
    rig: basketball
    images: false
  basketball_b:
    seed: 1401
    frames: 30
    rig: basketball
    images: false
    set:
      rig.clutter.count: 12
  panoptic_a:
    seed: 1402
    frames: 30
    rig: panoptic
    images: false
  panoptic_b:
    seed: 1403
    frames: 30
    rig: panoptic
    images: false
    set:
      rig.clutter.count: 10
  heterogeneous:
    seed: 1404
    frames: 30
    rig: heterogeneous
    images: false
    set:
      rig.clutter.count: 10
  mvor:
    seed: 1405
    frames: 30
    rig: mvor
    images: false
  random_1406:
    seed: 1406
    frames: 30
    rig: random
    images: false
    set:
      rig.clutter.count: 10
  random_1407:
    seed: 1407
    frames: 30
    rig: random
    images: false
  random_1408:
    seed: 1408
    frames: 30
    rig: random
    images: false
    set:
      rig.clutter.count: 10
      rig.props:
      - benches
      - equipment
  random_1409:
    seed: 1409
    frames: 30
    rig: random
    images: false
  random_1410:
    seed: 1410
    frames: 30
    rig: random
    images: false
    set:
      rig.clutter.count: 10
  random_1411:
    seed: 1411
    frames: 30
    rig: random
    images: false
    set:
      rig.clutter.count: 6
      rig.props:
      - walls
