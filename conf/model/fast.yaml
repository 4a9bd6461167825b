# @package pose
# CPU-efficient default pose network (pipeline.pose.nets.FastV2V): early fusion, strided 3^3 stem,
# work at G/2 and G/4, transposed-conv scores at G for the sub-voxel soft-argmax. docs/pose.md.
# Composed under `pose`, over the generated defaults (conf/defaults/pose.yaml: 32^3 cube of 2 m).
model: fast
cube:
  # Gaussian sigma in metres at the cube centre's depth, per view: the same evidence width in the
  # cube on every rig (a fixed pixel sigma is 3x wider on the far basketball rig than on the near
  # panoptic one: a shift of the input between rigs; measured effect in docs/pose.md)
  sigma_m: 0.08
  # the cube turned to each person's facing, triangulated from its 2D detections
  # (pipeline/pose/orient.py; LiDAR-only keeps world axes): measured in docs/pose.md ("Person-facing
  # cube"), in-rig fused 38.2 -> 37.7 mm on basketball and 34.8 -> 32.8 on panoptic
  orient: facing
  # LiDAR input: occupancy + each node's position in the cube (CoordConv): an empty node's place
  # relative to the points, which a fully convolutional net cannot tell (the LiDAR-only hip error
  # was the cube centre's); measured in docs/pose.md ("LiDAR only"): better for every variant
  lidar_features: coords
