# Operating-room-like rig (MVOR, DESIGN.md section 8): 3 ceiling-mounted nodes in a cluttered
# room; the Mid-100 is simulated as three rosettes.
name: mvor
bounds: [-2.0, 2.0, -1.5, 1.5]
num_people: 3
props: [walls, equipment]
nodes:
  - {name: node0, position: [-2.8, 2.3, 2.6], target: [0.0, 0.0, 0.8]}
  - {name: node1, position: [2.8, 2.3, 2.6], target: [0.0, 0.0, 0.8]}
  - {name: node2, position: [0.0, -2.3, 2.6], target: [0.0, 0.0, 0.8]}
camera:
  width: 640
  height: 480
  fx: 538.0
  fy: 538.0
  dist: [0.0, 0.0, 0.0, 0.0, 0.0]
