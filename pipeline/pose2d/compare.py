"""Estimated 2D poses against reference 2D poses (a folder's provided ones, or simulated labels).

mean_px: mean pixel distance over the joints both sides have. pck10: fraction of the reference's
joints whose estimate lies within 0.1 x the diagonal of the reference pose's bounding box; a
reference joint the estimator did not give (view or joint dropped) counts as a miss, so a
dropped view lowers PCK instead of vanishing from it.
"""
from __future__ import annotations

import numpy as np

from sim.labels import keypoints_seen


def compare_2d(est: np.ndarray, ref: np.ndarray, threshold: float = 0.1) -> dict:
    """est, ref: (..., 15, 3) [u, v, score] in the same pixels. Returns the figures and counts."""
    est = np.asarray(est, dtype=np.float64).reshape(-1, 15, 3)
    ref = np.asarray(ref, dtype=np.float64).reshape(-1, 15, 3)
    ok_ref, ok_est = keypoints_seen(ref), keypoints_seen(est)
    errs, hits, total, views, dropped = [], 0, 0, 0, 0
    for e, r, vr, ve in zip(est, ref, ok_ref, ok_est):
        if vr.sum() < 2:
            continue
        views += 1
        dropped += int(not ve.any())
        diag = float(np.linalg.norm(r[vr, :2].max(0) - r[vr, :2].min(0)))
        both = vr & ve
        d = np.linalg.norm(e[both, :2] - r[both, :2], axis=1)
        errs.append(d)
        hits += int((d <= threshold * diag).sum())
        total += int(vr.sum())
    d = np.concatenate(errs) if errs else np.zeros(0)
    return {"mean_px": float(d.mean()) if len(d) else float("nan"),
            "pck10": hits / total if total else float("nan"),
            "joints": int(len(d)), "reference_joints": total, "views": views, "views_dropped": dropped}
