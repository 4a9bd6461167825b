"""Joint sets shared by the simulator, the pipeline and the importers.

JOINTS15 is the LiCamPose layout (CMU Panoptic "coco19", first 15), so the authors' datasets
import without remapping. COCO17 is the standard COCO keypoint order. "l_" is anatomical left.
"""
JOINTS15 = ("neck", "nose", "mid_hip", "l_shoulder", "l_elbow", "l_wrist", "l_hip", "l_knee",
            "l_ankle", "r_shoulder", "r_elbow", "r_wrist", "r_hip", "r_knee", "r_ankle")
J15 = {name: i for i, name in enumerate(JOINTS15)}
ROOT15 = J15["mid_hip"]
# The project's one neck: the midpoint of the two shoulder joints (docs/dataset.md, "Joints"), as
# ViTPose/COCO-derived data and the 2D estimator define it; simulated labels follow it too.
NECK_FROM15 = (J15["l_shoulder"], J15["r_shoulder"])
# Part of every dataset's fingerprint (sim.generate.config_fingerprint): changing a joint's
# definition must change it, so that an older dataset is not resumed with new labels.
JOINT_DEFINITION = "neck=mid(l_shoulder,r_shoulder)"


def neck_from_shoulders(joints15):
    """The neck (..., D) of joints (..., 15, D): the midpoint of l_shoulder and r_shoulder."""
    return (joints15[..., NECK_FROM15[0], :] + joints15[..., NECK_FROM15[1], :]) / 2

BONES15 = ((0, 1), (0, 2), (0, 3), (3, 4), (4, 5), (0, 9), (9, 10), (10, 11), (2, 6), (2, 12),
           (6, 7), (7, 8), (12, 13), (13, 14))

# Left/right bone pairs (used by the symmetry prior) and the joint permutation of a mirror flip.
SYMMETRIC_BONES15 = (((0, 3), (0, 9)), ((3, 4), (9, 10)), ((4, 5), (10, 11)), ((2, 6), (2, 12)),
                     ((6, 7), (12, 13)), ((7, 8), (13, 14)))
FLIP15 = (0, 1, 2, 9, 10, 11, 12, 13, 14, 3, 4, 5, 6, 7, 8)

COCO17 = ("nose", "l_eye", "r_eye", "l_ear", "r_ear", "l_shoulder", "r_shoulder", "l_elbow",
          "r_elbow", "l_wrist", "r_wrist", "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle",
          "r_ankle")
C17 = {name: i for i, name in enumerate(COCO17)}
FLIP17 = (0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15)


def joints15_from_coco17(coco, xp=None):
    """Build the 15-joint layout from COCO-17 keypoints (..., 17, D).

    neck = mid-shoulder and mid_hip = mid-hip, as Panoptic-trained pipelines approximate them when
    only COCO keypoints are available (e.g. ViTPose output).
    """
    import numpy as np

    xp = xp or np
    c = coco
    neck = (c[..., C17["l_shoulder"], :] + c[..., C17["r_shoulder"], :]) / 2
    mid_hip = (c[..., C17["l_hip"], :] + c[..., C17["r_hip"], :]) / 2
    order = [None, "nose", None, "l_shoulder", "l_elbow", "l_wrist", "l_hip", "l_knee", "l_ankle",
             "r_shoulder", "r_elbow", "r_wrist", "r_hip", "r_knee", "r_ankle"]
    cols = []
    for i, name in enumerate(order):
        if i == 0:
            cols.append(neck)
        elif i == 2:
            cols.append(mid_hip)
        else:
            cols.append(c[..., C17[name], :])
    return xp.stack(cols, axis=-2)
