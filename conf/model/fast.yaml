# @package pose
# CPU-efficient default pose network (pipeline.pose.nets.FastV2V): early fusion, strided 3^3 stem,
# work at G/2 and G/4, transposed-conv scores at G for the sub-voxel soft-argmax. docs/pose.md.
model: fast
width: 16
beta: 100.0
cube:
  edge: 2.0
  grid: 32
  heatmap_scale: 0.25
  sigma: 2.0
