"""The cube's orientation about the vertical: world axes, or the person's facing (`cube.orient`).

    from pipeline.pose.orient import facing_yaw, reference_rotation
    yaw = facing_yaw(sample.cameras, sample.det2d)        # radians, NaN when it cannot be told

`orient: world` (the former behaviour): the network sees a person in any orientation about the
vertical (training draws the rotation uniformly in +-`augment.rotate_z`, test-time views are spread
over the full circle), so it must learn every facing direction. `orient: facing`: the person's
forward direction is estimated from its own 2D detections (DLT of the two shoulders and the two
hips, sim's one camera model through pipeline.baselines.dlt), and the cube is turned so that the
person faces +x, up to a random turn within +-`cube.orient_jitter` degrees (the estimate's own
error, and what training draws; test-time views spread over the same range). Why: a small network
trained for a few hundred steps spends much of its capacity on orientation; a person-centred frame
is the usual normalisation in 3D pose estimation, and the 2D detections are already an input, so it
costs nothing at run time but four triangulations. A person whose shoulders and hips are seen in
fewer than two views (a person hidden from the cameras) keeps the world axes and the full-circle
rotation, as before, in training and at test alike. A model without camera input (LiDAR only)
takes the facing from its points instead (pipeline.pose.point_facing: the torso band's principal
axis, front by the head band), so each modality's input alone decides its frame.

Forward direction: the same as DESIGN.md's cross(neck -> mid_hip, neck -> l_shoulder), taken from
the left-right vectors of shoulders and hips (forward = left x up), which two views suffice for.
"""
from __future__ import annotations

import math

import numpy as np

from pipeline.baselines.dlt import triangulate_joints
from sim.skeleton import J15

# shoulders and hips, left then right
FACING_JOINTS = (J15["l_shoulder"], J15["r_shoulder"], J15["l_hip"], J15["r_hip"])
MIN_LATERAL_M = 0.05   # a shoulder or hip pair closer than this in x-y (bad triangulation) says nothing


def facing_yaw(cameras, det2d, origin=None) -> float:
    """Yaw (radians, counter-clockwise from +x about +z) of the person's forward direction from its
    2D detections det2d (V, 15, 3) [u, v, score] in `cameras`; NaN when neither the shoulders nor
    the hips triangulate (each joint seen in >= 2 views) to a pair at least 5 cm apart. `origin`:
    triangulate relative to this point (the cube centre), so that the yaw turns exactly with the
    world about it."""
    det2d = np.asarray(det2d, dtype=np.float64)
    if det2d.ndim != 3 or det2d.shape[0] == 0 or len(cameras) < 2:
        return math.nan
    X = triangulate_joints(list(cameras), det2d[:, FACING_JOINTS], origin=origin)
    lateral = []
    for left, right in ((0, 1), (2, 3)):
        v = (X[left] - X[right])[:2]
        n = float(np.hypot(*v)) if np.isfinite(v).all() else 0.0
        if n >= MIN_LATERAL_M:
            lateral.append(v / n)
    if not lateral:
        return math.nan
    lx, ly = np.mean(lateral, axis=0)
    # forward = left x up = (ly, -lx, 0)
    return math.atan2(-lx, ly)


SOURCES = ("detections", "points")


def facing_source(uses_camera: bool) -> str:
    """Where a model's facing comes from: its 2D detections if it reads the cameras (fused and
    camera-only alike, so they share batches), else its LiDAR points (a camera-only model never
    sees the points, a LiDAR-only one never the 2D)."""
    return "detections" if uses_camera else "points"


def facing_groups(cube, uses_camera: dict) -> list[list]:
    """The names of `uses_camera` ({name: whether that model reads the cameras}) split into groups
    that can share augmented batches or test-time views: one group, unless `cube.orient: facing`
    mixes models with and without camera input, whose facings come from different inputs
    (facing_source), so they are turned differently: camera models first, then the others."""
    names = list(uses_camera)
    if cube.orient != "facing":
        return [names]
    groups = [[k for k in names if uses_camera[k]], [k for k in names if not uses_camera[k]]]
    return [g for g in groups if g]


def reference_rotation(sample, cube, source: str = "detections") -> tuple[float, float] | None:
    """(angle, spread), radians, for `cube.orient: facing`: the rotation about the vertical that
    turns the person to face +x (-yaw) and the half-range of the turns drawn around it
    (cube.orient_jitter); None for `orient: world` or when the facing cannot be told (the caller
    then uses world axes and the full circle). `source`: "detections" (facing_yaw of the 2D) or
    "points" (pipeline.pose.point_facing, for models without camera input)."""
    if cube.orient != "facing":
        return None
    if source == "detections":
        yaw = facing_yaw(sample.cameras, sample.det2d, origin=sample.center)
    elif source == "points":
        from pipeline.pose.point_facing import points_facing_yaw

        yaw = points_facing_yaw(sample.points) if sample.points is not None else math.nan
    else:
        raise ValueError(f"source: must be one of {list(SOURCES)}, got {source!r}")
    if not math.isfinite(yaw):
        return None
    return -yaw, math.radians(cube.orient_jitter)


def view_angles(samples, cube, n: int, source: str = "detections") -> np.ndarray:
    """(n, N) rotation angles of the n test-time views of each sample: world axes (or an unknown
    facing) k * 2 pi / n; facing: -yaw + the k-th of n turns spread evenly over +-orient_jitter,
    view 0 being the plain facing frame."""
    k = np.arange(int(n), dtype=np.float64)
    world = 2 * np.pi * k / n
    out = np.empty((int(n), len(samples)))
    for i, s in enumerate(samples):
        ref = reference_rotation(s, cube, source)
        out[:, i] = world if ref is None else ref[0] + ref[1] * (np.mod(2 * k / n + 1, 2) - 1)
    return out
