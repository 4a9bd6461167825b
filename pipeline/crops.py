"""The contract between detection and pose estimation (DESIGN.md section 7), re-exported from its
home sim.persons (the dataset reader needs it too, and sim/ never imports pipeline/):

For each person box, the points inside the (slightly enlarged) box; the pose cube is centred at the
centre of the axis-aligned bounding box of those points (not the box centre), as in LiCamPose.
Boxes are (cx, cy, cz, l, w, h, yaw): centre, length along the heading, width, height, yaw about z.
"""
from __future__ import annotations

from sim.geometry import points_in_box, world_to_box_frame
from sim.persons import PersonCrop, cube_center, person_crops

__all__ = ["PersonCrop", "cube_center", "person_crops", "points_in_box", "world_to_box_frame"]
