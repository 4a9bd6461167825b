# A 30 m x 16 m field, six nodes 4 m high around it (camera + Mid-100 each), eight persons: an area
# larger than the detector's training grid (pipeline.detect.covering grows it; docs/adapt.md,
# "Rigs with few views").
name: field
bounds: [-15.0, 15.0, -8.0, 8.0]
num_people: 8
props: []
camera: {width: 1920, height: 1080, fx: 1400.0, fy: 1400.0, dist: [0.0, 0.0, 0.0, 0.0, 0.0]}
nodes:
  - {name: n0, position: [-18.0, 0.0, 4.0], target: [-5.0, 0.0, 0.9], lidar: {model: mid100}}
  - {name: n1, position: [18.0, 0.0, 4.0], target: [5.0, 0.0, 0.9], lidar: {model: mid100}}
  - {name: n2, position: [-8.0, 11.0, 4.0], target: [-6.0, 0.0, 0.9], lidar: {model: mid100}}
  - {name: n3, position: [8.0, 11.0, 4.0], target: [6.0, 0.0, 0.9], lidar: {model: mid100}}
  - {name: n4, position: [-8.0, -11.0, 4.0], target: [-6.0, 0.0, 0.9], lidar: {model: mid100}}
  - {name: n5, position: [8.0, -11.0, 4.0], target: [6.0, 0.0, 0.9], lidar: {model: mid100}}
