"""Left/right consistency of one person's 2D poses across calibrated views.

Single-image estimators confuse the left and right limbs of a person seen from the side or the
back (measured on the real BasketBall frame: BlazePose swaps the legs of walking players in one
view of four), and one swapped view pulls a triangulation or the fused network's averaged
heatmaps apart. With three or more views the other views vote: for each view and each limb pair
(arms: shoulder, elbow, wrist; legs: hip, knee, ankle), the view's keypoints are compared with
the projection of the DLT triangulation of the *other* views, as labelled and with that pair's
left and right exchanged; the exchange is kept when it lowers the reprojection error by more
than `gain` (default: to under half).
"""
from __future__ import annotations

import numpy as np

from pipeline.baselines.dlt import triangulate_joints
from sim.geometry import Camera
from sim.skeleton import J15

LIMB_PAIRS = {
    "arms": [(J15["l_shoulder"], J15["r_shoulder"]), (J15["l_elbow"], J15["r_elbow"]),
             (J15["l_wrist"], J15["r_wrist"])],
    "legs": [(J15["l_hip"], J15["r_hip"]), (J15["l_knee"], J15["r_knee"]), (J15["l_ankle"], J15["r_ankle"])],
}


def _has_pose(kp: np.ndarray) -> bool:
    return bool((np.nan_to_num(kp[:, 2]) > 0).any())


def _reprojection(cam: Camera, X: np.ndarray, kp: np.ndarray, joints) -> float:
    uv, _ = cam.project(X[list(joints)], distort=False)
    d = np.linalg.norm(uv - kp[list(joints), :2], axis=1)
    ok = np.isfinite(d) & (np.nan_to_num(kp[list(joints), 2]) > 0)
    return float(d[ok].mean()) if ok.sum() >= len(joints) // 2 else float("nan")


def fix_left_right(cameras: list[Camera], det2d: np.ndarray, gain: float = 0.5,
                   min_views: int = 3) -> tuple[np.ndarray, list[str]]:
    """det2d (V, 15, 3) of one person -> (corrected copy, one note per exchange made)."""
    det = np.array(det2d, dtype=np.float64, copy=True)
    views = [v for v in range(len(cameras)) if _has_pose(det[v])]
    notes: list[str] = []
    if len(views) < min_views:
        return det, notes
    for v in views:
        others = det.copy()
        others[v, :, 2] = 0.0
        X = triangulate_joints(cameras, others)
        for limb, pairs in LIMB_PAIRS.items():
            joints = [j for pair in pairs for j in pair]
            swapped = det[v].copy()
            for a, b in pairs:
                swapped[[a, b]] = det[v][[b, a]]
            e0 = _reprojection(cameras[v], X, det[v], joints)
            e1 = _reprojection(cameras[v], X, swapped, joints)
            if np.isfinite(e0) and np.isfinite(e1) and e1 < gain * e0:
                det[v] = swapped
                notes.append(f"{cameras[v].name or f'view {v}'}: {limb} left/right exchanged "
                             f"(reprojection {e0:.1f} -> {e1:.1f} px)")
    return det, notes
