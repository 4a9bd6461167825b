# @package pose
# The LiCamPose network (pipeline.pose.nets.PaperV2VFusion): three V2V nets, ~10.15 M parameters,
# 2 m cube at 64^3 as in the paper. Needs a GPU: ~0.08 training samples/s at 64^3 on 2 CPU cores.
model: paper
width: 16        # unused by the paper net
beta: 100.0
cube:
  edge: 2.0
  grid: 64
  heatmap_scale: 0.25
  sigma: 2.0
