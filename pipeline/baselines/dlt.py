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

    Views with non-finite uv, weight <= 0 or a non-finite projection are skipped; fewer than `min_views` usable views, or a
    solution at infinity, gives NaN (3,)."""
    uv = np.asarray(uv, dtype=np.float64)
    return triangulate_points(projections, uv[:, None], np.asarray(weights, dtype=np.float64)[:, None],
                              min_views)[0]


def triangulate_points(projections: np.ndarray, uv: np.ndarray, weights: np.ndarray,
                       min_views: int = 2) -> np.ndarray:
    """Triangulate J points at once, each from its own usable views: projections (V,3,4), uv
    (V,J,2), weights (V,J) -> (J,3), NaN rows as in triangulate_dlt. One batched SVD: an unusable
    view contributes zero rows, which leave A^T A, and so the solution, unchanged."""
    P = np.asarray(projections, dtype=np.float64)
    usable_camera = np.isfinite(P).all((1, 2))    # a camera with a NaN calibration (or origin) places nothing
    P = np.where(usable_camera[:, None, None], P, 0.0)
    uv = np.asarray(uv, dtype=np.float64)
    w = np.nan_to_num(np.asarray(weights, dtype=np.float64), nan=0.0)
    ok = np.isfinite(uv).all(-1) & (w > 0) & usable_camera[:, None]     # (V, J)
    J = uv.shape[1]
    out = np.full((J, 3), np.nan)
    solvable = ok.sum(0) >= min_views
    if not solvable.any():
        return out
    uv_ok = np.where(ok[..., None], uv, 0.0)
    rows = np.stack([uv_ok[..., 0, None] * P[:, None, 2] - P[:, None, 0],
                     uv_ok[..., 1, None] * P[:, None, 2] - P[:, None, 1]], axis=1)  # (V, 2, J, 4)
    norm = np.maximum(np.sqrt((rows * rows).sum(-1, keepdims=True)), 1e-12)
    rows = rows / norm * np.where(ok, w, 0.0)[:, None, :, None]
    A = rows.transpose(2, 0, 1, 3).reshape(J, -1, 4)[solvable]          # (J', 2V, 4)
    _, _, Vt = np.linalg.svd(A)
    X = Vt[:, -1]
    finite = np.abs(X[:, 3]) >= 1e-12
    sol = np.full((len(X), 3), np.nan)
    sol[finite] = X[finite, :3] / X[finite, 3:]
    out[solvable] = sol
    return out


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
    if len(cameras) < max(min_views, 1):   # e.g. a rig without cameras: no joint is placed
        return np.full((det2d.shape[1], 3), np.nan)
    P = np.stack([c.projection_matrix() for c in cameras])
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64).reshape(3)
    if origin is not None:
        P = P.copy()
        P[:, :, 3] += P[:, :, :3] @ o          # P @ [[I, o], [0, 1]]
    uv = undistort_views(cameras, det2d[..., :2])
    return triangulate_points(P, uv, det2d[..., 2], min_views) + o


def undistort_views(cameras: list[Camera], uv: np.ndarray) -> np.ndarray:
    """`undistort_pixels` of every view at once: uv (V, ..., 2) pixels of cameras[v] -> the same
    shape. One fixed-point iteration over all views (each with its own coefficients) instead of
    one per view: the iteration's 20 steps on a few points each were most of a facing estimate."""
    uv = np.asarray(uv, dtype=np.float64)
    lens = [v for v, c in enumerate(cameras) if np.any(c.dist)]
    if not lens:
        return uv
    out = uv.copy()
    K = np.stack([cameras[v].K for v in lens])                            # (L, 3, 3)
    Kinv = np.linalg.inv(K)
    flat = uv[lens].reshape(len(lens), -1, 2)
    xy_d = flat @ Kinv[:, :2, :2].transpose(0, 2, 1) + Kinv[:, None, :2, 2]
    xy = undistort_normalized(xy_d, np.stack([cameras[v].dist for v in lens]))
    out[lens] = (xy @ K[:, :2, :2].transpose(0, 2, 1) + K[:, None, :2, 2]).reshape(uv[lens].shape)
    return out


def undistort_pixels(camera: Camera, uv: np.ndarray) -> np.ndarray:
    """Pixels (..., 2) of `camera` as the distortion-free pinhole K [R | t] would see them (NaN
    stays NaN); the identity for a camera without distortion."""
    return undistort_views([camera], np.asarray(uv, dtype=np.float64)[None])[0]
