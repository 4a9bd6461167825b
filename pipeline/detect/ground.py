"""Input sanitising and ground-plane estimation shared by both detectors.

Neither detector assumes the floor is at z = 0: the real BasketBall floor is z = -1.235. Heights
are taken relative to a plane fitted by a seeded, vectorised RANSAC over the lowest points."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.io.clouds import finite_rows
from sim.errors import UserError
from sim.rng import rng_for


@dataclass
class GroundPlane:
    """z = a*x + b*y + c (a near-horizontal plane)."""
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0

    def height(self, points: np.ndarray) -> np.ndarray:
        """Height of each point above the plane, measured along z."""
        return points[:, 2] - (self.a * points[:, 0] + self.b * points[:, 1] + self.c)

    def z_at(self, x, y):
        return self.a * np.asarray(x) + self.b * np.asarray(y) + self.c


def sanitize_points(points, intensity=None, *, name: str = "points"):
    """Validate shape/dtype, drop rows with a non-finite coordinate (with a warning that says how
    many), and return float32 (N, 3) points and (N,) intensity or None.

    Documented fallback: NaN/inf rows are dropped, not an error, because real LiDAR drivers emit
    NaN for missing returns."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise UserError(f"{name}: expected an (N, 3+) array, got shape {points.shape}")
    if not np.issubdtype(points.dtype, np.number):
        raise UserError(f"{name}: expected numeric coordinates, got dtype {points.dtype}")
    xyz = points[:, :3].astype(np.float32, copy=False)
    if intensity is None and points.shape[1] >= 4:
        intensity = points[:, 3]
    if intensity is not None:
        intensity = np.asarray(intensity, dtype=np.float32).reshape(-1)
        if len(intensity) != len(xyz):
            raise UserError(f"{name}: {len(intensity)} intensities for {len(xyz)} points")
    finite = finite_rows(xyz, name, stacklevel=2)
    if intensity is not None:
        intensity = np.where(np.isfinite(intensity), intensity, 0.0).astype(np.float32)
    if not finite.all():
        xyz = xyz[finite]
        intensity = None if intensity is None else intensity[finite]
    return np.ascontiguousarray(xyz), intensity


def estimate_ground(points: np.ndarray, *, iterations: int = 64, threshold: float = 0.05,
                    seed: int = 0, max_tilt_deg: float = 10.0, sample: int = 1500) -> GroundPlane:
    """Fit the floor: RANSAC on the lowest part of the cloud, restricted to near-horizontal planes.

    The candidates are the points in the lowest 30 % of the height range (people and clutter stand
    above the floor), subsampled to `sample` points; all `iterations` hypotheses are scored at once.
    Falls back to a horizontal plane at the 2nd z-percentile when no plane is found (e.g. a cloud
    with no floor) — documented, never an error; an empty cloud gives z = 0."""
    if len(points) == 0:
        return GroundPlane()
    rng = rng_for(seed, "detect_ground")
    if len(points) > 5 * sample:
        # statistics of a large cloud from a random subset (with replacement: O(subset), not O(N))
        points = points[rng.integers(0, len(points), 5 * sample)]
    z = points[:, 2]
    z_lo = np.percentile(z, 1.0)
    z_hi = z_lo + 0.25          # the floor is the lowest surface; bench tops etc. stay out
    fallback = GroundPlane(0.0, 0.0, float(np.percentile(z, 2.0)))
    low = points[z <= z_hi].astype(np.float64)
    if len(low) < 3:
        return fallback
    if len(low) > sample:
        low = low[rng.integers(0, len(low), sample)]
    triples = low[rng.integers(0, len(low), size=(iterations, 3))]       # (H, 3, 3)
    normal = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norm = np.linalg.norm(normal, axis=1)
    ok = norm > 1e-9
    normal[ok] /= norm[ok, None]
    ok &= np.abs(normal[:, 2]) >= np.cos(np.radians(max_tilt_deg))
    if not ok.any():
        return fallback
    normal, anchor = normal[ok], triples[ok, 0]
    offset = -(normal * anchor).sum(axis=1)
    # elementwise rather than `low @ normal.T`: a BLAS call this small costs more in thread
    # start-up than it computes (measured 30-90 ms on a busy 2-core machine, vs ~1 ms)
    distance = np.abs(low[:, :1] * normal[:, 0] + low[:, 1:2] * normal[:, 1]
                      + low[:, 2:3] * normal[:, 2] + offset)                 # (n, H)
    inliers = (distance < threshold).sum(axis=0)
    best = int(np.argmax(inliers))
    if inliers[best] < max(3, 0.05 * len(low)):
        return fallback
    # least-squares refinement z = a x + b y + c on the winner's inliers
    mask = distance[:, best] < threshold
    design = np.c_[low[mask, 0], low[mask, 1], np.ones(mask.sum())]
    (a, b, c), *_ = np.linalg.lstsq(design, low[mask, 2], rcond=None)
    return GroundPlane(float(a), float(b), float(c))
