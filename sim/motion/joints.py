"""The motion representation's skeleton: the 22 SMPL body joints (SMPL-H / SMPL-X body part).

Every motion source (the embedded library, AMASS) is expressed as local joint rotations of this
joint set in SMPL's canonical body frame: x = the body's left, y = up, z = forward, the rest pose a
T-pose (arms horizontal along +-x, legs straight down, feet forward). A joint's local rotation is
relative to its parent, in the parent's frame; the root (pelvis) rotation maps the canonical body
frame into the world frame (z up).
"""
from __future__ import annotations

SMPL_JOINTS = ("pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2", "l_ankle",
               "r_ankle", "spine3", "l_foot", "r_foot", "neck", "l_collar", "r_collar", "head",
               "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist")
SJ = {name: i for i, name in enumerate(SMPL_JOINTS)}
SMPL_PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
NUM_JOINTS = len(SMPL_JOINTS)
