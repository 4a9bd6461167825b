# Panoptic-like rig (DESIGN.md section 8): 5 nodes (camera + Livox Mid-40) around a 5 m x 5 m stage.
defaults:
  - override /lidar@_global_.lidar: mid40

name: panoptic
bounds: [-2.5, 2.5, -2.5, 2.5]
num_people: 4
props: []
nodes:
  - {name: node0, position: [5.0, 0.0, 1.8], target: [0.0, 0.0, 0.9]}
  - {name: node1, position: [1.545, 4.755, 1.8], target: [0.0, 0.0, 0.9]}
  - {name: node2, position: [-4.045, 2.939, 1.8], target: [0.0, 0.0, 0.9]}
  - {name: node3, position: [-4.045, -2.939, 1.8], target: [0.0, 0.0, 0.9]}
  - {name: node4, position: [1.545, -4.755, 1.8], target: [0.0, 0.0, 0.9]}
camera:
  width: 1920
  height: 1080
  fx: 1000.0
  fy: 1000.0
  dist: [0.0, 0.0, 0.0, 0.0, 0.0]
