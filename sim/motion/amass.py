"""AMASS loader: SMPL+H / SMPL-X npz files -> MotionClip (the 22 SMPL body joints).

SMPL+H files hold `poses` (T, 156) axis-angle (root = [:3], body = [3:66], hands = [66:]),
`trans` (T, 3), `betas`, `gender`, `mocap_framerate`. The SMPL-X variant holds `root_orient`
(T, 3), `pose_body` (T, 63), `trans` and `mocap_frame_rate`. AMASS is z up already (the root
orientation maps SMPL's y-up canonical frame into it); `up_axis="y"` converts y-up captures.
Hands, jaw and eyes are dropped (anny's fingers follow the wrists); betas are not mapped to anny
phenotypes (no licensed SMPL model is available offline), so the avatar keeps its own shape and
the trajectory is scaled to it at retarget time (sim.motion.retarget).
"""
from __future__ import annotations

import os

import numpy as np

from sim.motion.clip import MotionClip
from sim.motion.joints import NUM_JOINTS
from sim.geometry import rotation_x
from sim.motion.rotations import axis_angle_to_matrix

_Y_UP_TO_Z_UP = rotation_x(np.pi / 2)


def _get(data, path, key):
    if key not in data:
        raise ValueError(f"{path}: missing key {key!r} (keys: {sorted(data.keys())})")
    return np.asarray(data[key])


def load_amass(path, pelvis_height: float = 0.93, up_axis: str = "z") -> MotionClip:
    """Read one AMASS npz (SMPL+H or SMPL-X layout) as a MotionClip at its capture rate."""
    name = os.fspath(path)
    if up_axis not in ("z", "y"):
        raise ValueError(f"up_axis: must be 'z' or 'y', got {up_axis!r}")
    try:
        npz = np.load(name, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{name}: cannot read as an npz file ({exc})") from None
    with npz as data:
        keys = set(data.keys())
        if "poses" in keys:
            poses = _get(data, name, "poses")
            if poses.ndim != 2 or poses.shape[1] < 3 * NUM_JOINTS:
                raise ValueError(f"{name}: key 'poses' must be (T, >=66) axis-angle, "
                                 f"got shape {poses.shape}")
            body = poses[:, :3 * NUM_JOINTS]
            fps_key = "mocap_frame_rate" if "mocap_frame_rate" in keys and \
                "mocap_framerate" not in keys else "mocap_framerate"
        elif "root_orient" in keys or "pose_body" in keys:
            root = _get(data, name, "root_orient")
            pose_body = _get(data, name, "pose_body")
            if root.ndim != 2 or root.shape[1] != 3:
                raise ValueError(f"{name}: key 'root_orient' must be (T, 3), got {root.shape}")
            if pose_body.ndim != 2 or pose_body.shape[1] != 3 * (NUM_JOINTS - 1) or \
                    len(pose_body) != len(root):
                raise ValueError(f"{name}: key 'pose_body' must be ({len(root)}, 63), "
                                 f"got {pose_body.shape}")
            body = np.concatenate([root, pose_body], axis=1)
            fps_key = "mocap_frame_rate" if "mocap_frame_rate" in keys else "mocap_framerate"
        else:
            raise ValueError(f"{name}: missing key 'poses' (SMPL+H) or 'root_orient' + "
                             f"'pose_body' (SMPL-X); keys: {sorted(keys)}")
        trans = _get(data, name, "trans")
        fps = _get(data, name, fps_key)
    T = len(body)
    if T == 0:
        raise ValueError(f"{name}: key 'poses' has no frames")
    if trans.shape != (T, 3):
        raise ValueError(f"{name}: key 'trans' must be ({T}, 3), got {trans.shape}")
    if fps.size != 1 or not np.isfinite(float(fps)) or float(fps) <= 0:
        raise ValueError(f"{name}: key {fps_key!r} must be a positive frame rate, got {fps}")
    body = body.astype(np.float64)
    trans = trans.astype(np.float64)
    if not (np.isfinite(body).all() and np.isfinite(trans).all()):
        raise ValueError(f"{name}: poses / trans contain NaN or inf")
    rotations = axis_angle_to_matrix(body.reshape(T, NUM_JOINTS, 3))
    if up_axis == "y":
        rotations[:, 0] = _Y_UP_TO_Z_UP @ rotations[:, 0]
        trans = trans @ _Y_UP_TO_Z_UP.T
    return MotionClip(rotations=rotations, trans=trans, fps=float(fps),
                      name=os.path.basename(name), source_pelvis_height=pelvis_height)
