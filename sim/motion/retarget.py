"""Retargeting: a MotionClip in the SMPL 22-joint representation -> what sim.avatars.AvatarSet.pose
takes (world segment rotations and pelvis positions) for one anny avatar.

Both the embedded library and AMASS go through `retarget_clip`: SMPL forward kinematics on the
rotations (global = parent global x local), the pelvis trajectory scaled from the source skeleton to
the avatar (leg-length-like ratio of standing pelvis heights) and optionally grounded: one constant
vertical offset per clip puts the lowest foot contact of the whole clip on z = 0, which keeps jumps
in the air. The rest-pose difference between SMPL (T-pose) and anny (A-pose) and the change of
axes are handled inside AvatarSet.pose, so here everything stays in SMPL's convention.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.motion.joints import NUM_JOINTS, SMPL_PARENTS

# Root rotation of a body standing upright facing world +x (z up): SMPL canonical x (left) ->
# world +y, y (up) -> world +z, z (forward) -> world +x.
UPRIGHT_FACING_X = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def global_rotations(rotations: np.ndarray) -> np.ndarray:
    """SMPL forward kinematics on rotations: (..., 22, 3, 3) local (root = world) -> global."""
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.shape[-3:] != (NUM_JOINTS, 3, 3):
        raise ValueError(f"global_rotations: expected (..., 22, 3, 3), got {rotations.shape}")
    out = np.empty_like(rotations)
    out[..., 0, :, :] = rotations[..., 0, :, :]
    for j in range(1, NUM_JOINTS):
        out[..., j, :, :] = out[..., SMPL_PARENTS[j], :, :] @ rotations[..., j, :, :]
    return out


@dataclass
class Retargeted:
    rotations: np.ndarray   # (T, 22, 3, 3) global segment rotations (AvatarSet.pose input)
    pelvis: np.ndarray      # (T, 3) world pelvis positions
    scale: float            # translation scale applied (avatar / source pelvis height)
    ground_offset: float    # vertical offset added to put the feet on the ground


def retarget_clip(clip, avatars, index: int, translation_scale: float | None = None,
                  ground: bool = True) -> Retargeted:
    """Retarget `clip` (MotionClip) onto avatar `index` of `avatars` (AvatarSet).

    The pelvis follows s * (trans - (0, 0, H_src)) + (0, 0, H_avatar), s = H_avatar / H_src unless
    `translation_scale` is given, so a standing source pelvis lands at the avatar's standing
    pelvis height and strides shrink for smaller bodies. With `ground`, a constant vertical
    offset makes the lowest foot contact over the clip touch z = 0."""
    H_avatar = float(avatars.pelvis_height[index])
    s = H_avatar / clip.source_pelvis_height if translation_scale is None \
        else float(translation_scale)
    rot = global_rotations(clip.rotations)
    pelvis = s * (clip.trans - np.array([0.0, 0.0, clip.source_pelvis_height]))
    pelvis[:, 2] += H_avatar
    offset = 0.0
    if ground:
        idx = np.full(clip.num_frames, index)
        gaps = avatars.ground_gap(avatars.pivots(rot, pelvis, idx), idx)
        offset = -float(gaps.min())
        pelvis[:, 2] += offset
    return Retargeted(rotations=rot, pelvis=pelvis, scale=s, ground_offset=offset)
