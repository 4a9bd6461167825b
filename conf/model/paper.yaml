# @package pose
# The LiCamPose network (pipeline.pose.nets.PaperV2VFusion): three V2V nets, ~10.15 M parameters,
# 2 m cube at 64^3 as in the paper. Needs a GPU: ~0.08 training samples/s at 64^3 on 2 CPU cores.
# Composed under `pose`, over the generated defaults (conf/defaults/pose.yaml).
model: paper
cube:
  grid: 64
  # Gaussian sigma in metres at the cube centre's depth, per view: the same evidence width in the
  # cube on every rig (a fixed pixel sigma is 3x wider on the far basketball rig than on the near
  # panoptic one: a shift of the input between rigs; measured effect in docs/pose.md)
  sigma_m: 0.08
