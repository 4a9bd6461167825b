"""Resampling a MotionClip to another frame rate: slerp for rotations, linear for translation."""
from __future__ import annotations

import numpy as np

from sim.motion.clip import MotionClip
from sim.motion.rotations import matrix_to_quat, quat_slerp, quat_to_matrix


def sample_clip(clip: MotionClip, times) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (N, 22, 3, 3) and trans (N, 3) at `times` (s, clamped to the clip's span)."""
    times = np.clip(np.atleast_1d(np.asarray(times, dtype=np.float64)), 0.0, clip.duration)
    x = times * clip.fps
    i0 = np.clip(np.floor(x).astype(np.int64), 0, clip.num_frames - 1)
    i1 = np.minimum(i0 + 1, clip.num_frames - 1)
    w = x - i0
    q = matrix_to_quat(clip.rotations)
    rot = quat_to_matrix(quat_slerp(q[i0], q[i1], w[:, None]))
    trans = clip.trans[i0] * (1 - w[:, None]) + clip.trans[i1] * w[:, None]
    return rot, trans


def resample(clip: MotionClip, fps: float = 10.0) -> MotionClip:
    """The clip at `fps` over the same time span (first frame kept, last one within the span)."""
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps: must be a positive number, got {fps}")
    n = int(np.floor(clip.duration * fps + 1e-9)) + 1
    rot, trans = sample_clip(clip, np.arange(n) / fps)
    return MotionClip(rotations=rot, trans=trans, fps=fps, name=clip.name,
                      source_pelvis_height=clip.source_pelvis_height)
