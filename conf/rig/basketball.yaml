# BasketBall-like rig (DESIGN.md section 8): 4 nodes (Livox Mid-100 + 2048x1536 camera on one pole)
# at the corners of a 28 m x 15 m court, aimed at the court centre, like the LiCamPose capture.
name: basketball
bounds: [-14.0, 14.0, -7.5, 7.5]   # xmin, xmax, ymin, ymax of the area people move in (m)
num_people: 10
props: [hoop, benches]
nodes:
  - {name: node0, position: [-16.0, 9.0, 1.5], target: [0.0, 0.0, 0.8]}
  - {name: node1, position: [16.0, 9.0, 1.5], target: [0.0, 0.0, 0.8]}
  - {name: node2, position: [16.0, -9.0, 1.5], target: [0.0, 0.0, 0.8]}
  - {name: node3, position: [-16.0, -9.0, 1.5], target: [0.0, 0.0, 0.8]}
camera:
  width: 2048
  height: 1536
  fx: 1207.0
  fy: 1207.0
  dist: [-0.10, 0.094, 0.0, 0.0, -0.017]   # k1 k2 p1 p2 k3, close to the real rig's lenses
