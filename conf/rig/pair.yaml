# Two nodes at 90 degrees around a 6 m x 6 m area (a Mid-100 and a Mid-40): the fewest views DLT
# can use, and two persons in line for one camera have only the other view to tell them apart
# (docs/adapt.md, "Rigs with few views").
name: pair
bounds: [-3.0, 3.0, -3.0, 3.0]
num_people: 3
props: []
camera: {width: 1280, height: 720, fx: 800.0, fy: 800.0, dist: [0.0, 0.0, 0.0, 0.0, 0.0]}
nodes:
  - {name: a, position: [6.0, 0.0, 2.2], target: [0.0, 0.0, 0.9], lidar: {model: mid100}}
  - {name: b, position: [0.0, 6.0, 2.2], target: [0.0, 0.0, 0.9], lidar: {model: mid40}}
