# One node (camera + Mid-100): nothing can be triangulated (DLT is not defined: null in the
# metrics), the networks see one view, and the adaptation's 2D term cannot fix depth
# (docs/adapt.md, "Rigs with few views").
name: single
bounds: [-2.5, 2.5, -2.0, 2.0]
num_people: 2
props: []
camera: {width: 1920, height: 1080, fx: 1100.0, fy: 1100.0, dist: [0.0, 0.0, 0.0, 0.0, 0.0]}
nodes:
  - {name: only, position: [6.5, 0.0, 2.0], target: [0.0, 0.0, 0.9], lidar: {model: mid100}}
