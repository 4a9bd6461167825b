# A heterogeneous three-node rig (docs/configs.md): a Livox Mid-40, a Livox Mid-100 and a 32-channel
# spinning LiDAR, each on its own pole with its own camera; only the wide-angle camera of node1 has
# lens distortion. Keys a node leaves out come from the rig defaults (`camera` below, the `lidar`
# group); `lidar: null` or `camera: null` would leave a node without that sensor.
name: heterogeneous
bounds: [-4.0, 4.0, -3.0, 3.0]
num_people: 4
props: []
camera:                      # the default camera of every node
  width: 1920
  height: 1080
  fx: 1100.0
  fy: 1100.0
  dist: [0.0, 0.0, 0.0, 0.0, 0.0]
nodes:
  - name: node0
    position: [-7.0, 0.0, 2.0]
    target: [0.0, 0.0, 0.9]
    lidar: {model: mid40}
  - name: node1              # wide-angle lens with barrel distortion, Mid-100
    position: [3.5, 6.0, 2.5]
    target: [0.0, 0.0, 0.9]
    camera: {width: 1280, height: 960, fx: 520.0, fy: 520.0, dist: [-0.28, 0.07, 0.0005, -0.0003, 0.0]}
    lidar: {model: mid100}
  - name: node2              # full extrinsics instead of position + target; a spinning LiDAR
    extrinsics:              # OpenCV world -> camera (X_cam = R X + t): at (3.5, -6, 1.6), aimed at (0, 0, 0.9)
      R: [[0.863779, 0.503871, 0.0], [0.050521, -0.086608, -0.994961], [-0.501332, 0.859426, -0.100266]]
      t: [0.0, 0.895465, 7.071644]
    lidar_offset: [0.0, 0.0, 0.3]
    lidar: {model: multiline, channels: 32, vertical_fov_deg: [-25.0, 15.0], horizontal_resolution_deg: 0.4}
