"""The contract between detection and pose estimation (DESIGN.md section 7).

For each person box, the points inside the (slightly enlarged) box; the pose cube is centred at the
centre of the axis-aligned bounding box of those points (not the box centre), as in LiCamPose.
Boxes are (cx, cy, cz, l, w, h, yaw): centre, length along the heading, width, height, yaw about z.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def points_in_box(points: np.ndarray, box, enlarge: float = 0.0) -> np.ndarray:
    """Boolean mask of points (N, 3) inside a yawed 3D box grown by `enlarge` metres per side."""
    cx, cy, cz, length, width, height, yaw = (float(v) for v in box[:7])
    d = points[:, :3] - np.array([cx, cy, cz])
    c, s = np.cos(yaw), np.sin(yaw)
    x_local = c * d[:, 0] + s * d[:, 1]
    y_local = -s * d[:, 0] + c * d[:, 1]
    return ((np.abs(x_local) <= length / 2 + enlarge) & (np.abs(y_local) <= width / 2 + enlarge)
            & (np.abs(d[:, 2]) <= height / 2 + enlarge))


def cube_center(points: np.ndarray) -> np.ndarray:
    """Centre of the axis-aligned bounding box of a person's points (N >= 1, 3)."""
    if len(points) == 0:
        raise ValueError("cube_center: a person crop has no points; use the box centre instead")
    return (points[:, :3].min(axis=0) + points[:, :3].max(axis=0)) / 2


@dataclass
class PersonCrop:
    box: np.ndarray          # (7,) the detected (or ground-truth) box
    points: np.ndarray       # (n, 3) points inside the enlarged box
    center: np.ndarray       # (3,) cube centre
    score: float = 1.0
    track_id: int = -1


def person_crops(points: np.ndarray, boxes: np.ndarray, scores=None, enlarge: float = 0.2,
                 track_ids=None) -> list[PersonCrop]:
    """Crops for every box. A box holding no points is centred on the box centre (a documented
    fallback: camera evidence alone then carries the pose)."""
    crops = []
    for i, box in enumerate(np.asarray(boxes).reshape(-1, 7)):
        inside = points[points_in_box(points, box, enlarge)] if len(points) else points[:0]
        center = cube_center(inside) if len(inside) else np.asarray(box[:3], dtype=np.float64)
        crops.append(PersonCrop(box=np.asarray(box, dtype=np.float64), points=inside[:, :3],
                                center=center, score=1.0 if scores is None else float(scores[i]),
                                track_id=-1 if track_ids is None else int(track_ids[i])))
    return crops
