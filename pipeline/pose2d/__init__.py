"""2D human poses from camera images, top-down from the persons' 3D extent (docs/pose.md, "2D poses
from images").

    from pipeline.pose2d import BlazePoseEstimator, Target, estimate_frame
    est = BlazePoseEstimator()                                   # pinned model, set-up installed
    res = estimate_frame(est, images, cameras, [Target(points=p) for p in person_clouds])
    res.det2d                                                    # (P, V, 15, 3) [u, v, score]

Modules: model (the model file, its hash, the set-up fetch), estimator (the interface and the
BlazePose/LiteRT implementation), crops (crop geometry, neighbour masks), frame (every person and
view of a frame), consistency (left/right agreement across views), compare (figures against
reference 2D), licampose (folders in the LiCamPose layouts), fill (a simulated dataset's copy with
the estimator's 2D detections); `python -m pipeline.pose2d DIR`, `python -m pipeline.pose2d.fill`.
"""
from pipeline.pose2d.estimator import BlazePoseEstimator, Pose2D, Pose2DEstimator
from pipeline.pose2d.frame import FramePoses2D, ImageError, Target, estimate_frame
from pipeline.pose2d.model import ModelFileError

__all__ = ["BlazePoseEstimator", "FramePoses2D", "ImageError", "ModelFileError", "Pose2D", "Pose2DEstimator",
           "Target", "estimate_frame"]
