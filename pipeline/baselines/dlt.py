"""Confidence-weighted algebraic (DLT) triangulation of 2D detections from calibrated views.

Each view with a finite keypoint and score > 0 contributes the two rows u P3 - P1 and v P3 - P2
(P = Camera.projection_matrix()), each normalised to unit length (so a far camera's rows are not
down-weighted by the scale of P) and then multiplied by the detection score. The point is the right
singular vector of the smallest singular value. Detections are undistorted first through the
project's one camera model (sim.geometry.undistort_normalized, the inverse of the OpenCV
distortion that Camera.project applies), so the pinhole P is exact for every lens; triangulating
the distorted pixels directly left an ~85 mm error floor on the basketball rig's lens.
"""
from __future__ import annotations

import numpy as np

from sim.geometry import Camera, undistort_normalized


def triangulate_dlt(projections: np.ndarray, uv: np.ndarray, weights: np.ndarray,
                    min_views: int = 2) -> np.ndarray:
    """Triangulate one point from V views. projections (V,3,4), uv (V,2), weights (V,).

    Views with non-finite uv or weight <= 0 are skipped; fewer than `min_views` usable views, or a
    solution at infinity, gives NaN (3,)."""
    P = np.asarray(projections, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    w = np.nan_to_num(np.asarray(weights, dtype=np.float64), nan=0.0)
    ok = np.isfinite(uv).all(-1) & (w > 0)
    if ok.sum() < min_views:
        return np.full(3, np.nan)
    rows = []
    for Pv, (u, v), wv in zip(P[ok], uv[ok], w[ok]):
        for r in (u * Pv[2] - Pv[0], v * Pv[2] - Pv[1]):
            rows.append(wv * r / max(np.linalg.norm(r), 1e-12))
    _, _, Vt = np.linalg.svd(np.stack(rows))
    X = Vt[-1]
    if abs(X[3]) < 1e-12:
        return np.full(3, np.nan)
    return X[:3] / X[3]


def triangulate_joints(cameras: list[Camera], det2d: np.ndarray, min_views: int = 2,
                       origin=None) -> np.ndarray:
    """Triangulate every joint of one person. det2d (V, J, 3) [u, v, score] -> (J, 3), NaN rows
    for joints seen in fewer than `min_views` views. `origin` (3,): solve in coordinates relative
    to this point (e.g. the person's cube centre); the algebraic error depends on where the world
    origin lies, so only then does the result move exactly with a rigid motion of the world about
    that point."""
    det2d = np.asarray(det2d, dtype=np.float64)
    if det2d.ndim != 3 or det2d.shape[0] != len(cameras) or det2d.shape[2] != 3:
        raise ValueError(f"det2d: expected ({len(cameras)}, J, 3), got {det2d.shape}")
    P = np.stack([c.projection_matrix() for c in cameras])
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64).reshape(3)
    if origin is not None:
        P = P.copy()
        P[:, :, 3] += P[:, :, :3] @ o          # P @ [[I, o], [0, 1]]
    uv = np.stack([undistort_pixels(c, det2d[v, :, :2]) for v, c in enumerate(cameras)])
    return np.stack([triangulate_dlt(P, uv[:, j], det2d[:, j, 2], min_views)
                     for j in range(det2d.shape[1])]) + o


def undistort_pixels(camera: Camera, uv: np.ndarray) -> np.ndarray:
    """Pixels (..., 2) of `camera` as the distortion-free pinhole K [R | t] would see them (NaN
    stays NaN); the identity for a camera without distortion."""
    uv = np.asarray(uv, dtype=np.float64)
    if not np.any(camera.dist):
        return uv
    K = camera.K
    Kinv = np.linalg.inv(K)
    xy_d = uv @ Kinv[:2, :2].T + Kinv[:2, 2]
    xy = undistort_normalized(xy_d, camera.dist)
    return xy @ K[:2, :2].T + K[:2, 2]
