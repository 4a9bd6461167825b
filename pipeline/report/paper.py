"""The paper's published numbers the report sets beside ours (Pan et al., "LiCamPose", WACV 2025),
as quoted in the project's design notes (../shared/DESIGN.md, section 7), each with the table of
the paper it comes from. They are constants of the publication, not results of this project: the
report never reads ../shared at run time."""
from __future__ import annotations

CITATION = "Pan et al., LiCamPose, WACV 2025"

# Table 1 (headline): MPJPE / PA-MPJPE in mm, on the real Panoptic and the BasketBallSync data.
TABLE1 = "Table 1"
POSE = {
    # our method key -> (paper's row name, training, {rig: (mpjpe, pa_mpjpe)})
    "fused": ("LiCamPose (RGB + LiDAR)", "supervised",
              {"panoptic": (14.44, 11.61), "basketball": (31.84, 27.36)}),
    "camera_only": ("VoxelPose (RGB)", "supervised",
                    {"panoptic": (14.91, 11.88), "basketball": (40.80, 34.34)}),
    "lidar_only": ("LiDAR only", "supervised",
                   {"panoptic": (164.30, 148.78), "basketball": (136.01, 123.22)}),
    "dlt": ("DLT triangulation", "unsupervised",
            {"panoptic": (38.26, 44.77), "basketball": (101.49, 62.77)}),
}
ADAPTED = {
    "fused": ("LiCamPose, unsupervised (pretrained on the other rig)",
              {"panoptic": (22.00, 15.96), "basketball": (72.92, 62.72)}),
    "camera_only": ("RGB only, unsupervised", {"panoptic": (25.72, 17.24), "basketball": (263.05, 183.85)}),
}

# Detection (paper's detection comparison): AP50 / AP70 in percent, 3D boxes.
DETECTION_SOURCE = "the detection comparison"
DETECTION = [
    ("BasketBall", "PointPillars", 89.77, 69.96),
    ("BasketBall", "PointPillars, pretrained on synthetic only", 88.17, 44.26),
    ("BasketBall", "MVDet (RGB)", 69.41, 37.66),
    ("Panoptic", "PointPillars", 73.83, 13.97),
    ("Panoptic", "VoxelPose", 21.17, 0.19),
]

# Loss ablation of the unsupervised adaptation, on BasketBallSync (MPJPE mm).
ABLATION_SOURCE = "the loss ablation on BasketBallSync"
ABLATION = {"2d": ("2D only", 84.49), "2d_3d": ("2D + 3D", 77.38), "2d_prior": ("2D + prior", 76.45),
            "all": ("2D + 3D + prior (all)", 72.92)}

# Scene-setup study: pretrained on a simulated rig, tested on Panoptic without adaptation (MPJPE mm).
SCENE_SOURCE = "the scene-setup study"
SCENE = {"matched": ("simulated rig matching Panoptic", 23.15),
         "basketball": ("simulated BasketBall rig", 82.61)}
