# Five nodes, not all with both sensors: two with camera + LiDAR, two camera-only (one a
# wide-angle lens with barrel distortion), one LiDAR-only (a 32-channel spinning LiDAR); 4 persons
# on 6 m x 5 m (docs/adapt.md, "Rigs with few views").
name: mixed
bounds: [-3.0, 3.0, -2.5, 2.5]
num_people: 4
props: []
camera: {width: 1920, height: 1080, fx: 1050.0, fy: 1050.0, dist: [0.0, 0.0, 0.0, 0.0, 0.0]}
nodes:
  - {name: n0, position: [6.0, 0.5, 2.0], target: [0.0, 0.0, 0.9], lidar: {model: mid100}}
  - {name: n1, position: [-6.0, -0.5, 2.0], target: [0.0, 0.0, 0.9], lidar: {model: mid40}}
  - {name: n2, position: [1.0, 5.5, 3.0], target: [0.0, 0.0, 0.9], lidar: null}
  - {name: n3, position: [-1.0, -5.5, 3.0], target: [0.0, 0.0, 0.9], lidar: null,
     camera: {width: 1280, height: 960, fx: 600.0, fy: 600.0, dist: [-0.2, 0.05, 0.0, 0.0, 0.0]}}
  - {name: n4, position: [4.5, -4.5, 1.5], target: [0.0, 0.0, 0.9], camera: null,
     lidar: {model: multiline, channels: 32, vertical_fov_deg: [-25.0, 15.0], horizontal_resolution_deg: 0.4}}
