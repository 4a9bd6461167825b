"""A person's facing from its LiDAR points alone (for models without camera input).

    from pipeline.pose.point_facing import points_facing_yaw
    yaw = points_facing_yaw(sample.points)      # radians, NaN when it cannot be told

Why: a LiDAR-only network trained in world axes must learn every facing direction from sparse
points (~300 per person on the basketball rig, 1-2 per 6 cm voxel) and, in the default study's
600 steps, does not: its yaw error is uniform (median ~90 deg), so under the L1 loss it hedges and
pulls the limbs onto the body axis (docs/pose.md, "LiDAR only"). `pipeline.pose.orient` turns the
cube to the person's facing (`cube.orient: facing`): from the 2D detections for models that read
the cameras, from this estimate for a LiDAR-only model, which has no 2D. The points carry the
facing too:

- axis: the principal horizontal direction of the torso band (points between 45 % and 85 % of the
  crop's height range, hips to shoulders) is the shoulder line: a body is wider than deep. Measured
  on 600 basketball-rig persons: median error 8 deg, 90 % within 28 deg (all points instead of the
  band: median 22 deg, the arms and legs pull it off).
- sign (front or back): the head band (the top 12 % of the height range) sits in front of the
  torso band's centroid (head carriage, face): right for 87 % of those persons (the feet: 57 %).

Forward is left x up, as in pipeline.pose.orient, so the yaw is comparable with `facing_yaw`. The
estimate turns exactly with the world about the vertical (every step is a centroid, a covariance
or a sign of a dot product), so a rotated sample gets the rotated yaw.
"""
from __future__ import annotations

import math

import numpy as np

TORSO_BAND = (0.45, 0.85)   # fractions of the crop's height range: hips to shoulders
HEAD_BAND = 0.88            # the top of the crop from this fraction up: the head
MIN_POINTS = 8              # fewer points say nothing about the facing
MIN_HEIGHT_M = 0.3          # a crop flatter than this (a fallen person, a fragment) neither


def points_facing_yaw(points, torso_band=TORSO_BAND, head_band: float = HEAD_BAND,
                      min_points: int = MIN_POINTS) -> float:
    """Yaw (radians, counter-clockwise from +x about +z) of the forward direction of the person
    whose points (n, 3) world metres, z up, are given (non-finite rows ignored); NaN with fewer
    than `min_points` points, a height range under 0.3 m, fewer than 3 points in the torso band
    or a torso band with no dominant horizontal direction."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.isfinite(p).all(1)]
    if len(p) < max(int(min_points), 3):
        return math.nan
    z0, z1 = float(p[:, 2].min()), float(p[:, 2].max())
    height = z1 - z0
    if height < MIN_HEIGHT_M:
        return math.nan
    lo, hi = torso_band
    torso = p[(p[:, 2] >= z0 + lo * height) & (p[:, 2] <= z0 + hi * height), :2]
    if len(torso) < 3:
        return math.nan
    centroid = torso.mean(0)
    q = torso - centroid
    evals, evecs = np.linalg.eigh(q.T @ q)
    if not evals[1] > 1.05 * evals[0]:
        return math.nan          # round in x-y: no shoulder line to read
    lateral = evecs[:, 1]
    forward = np.array([lateral[1], -lateral[0]])      # left x up, for either sign of `lateral`
    head = p[p[:, 2] >= z0 + head_band * height, :2]
    if len(head) and float((head.mean(0) - centroid) @ forward) < 0:
        forward = -forward
    return math.atan2(forward[1], forward[0])
