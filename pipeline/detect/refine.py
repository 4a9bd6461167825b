"""Point-based refinement of detected boxes (after PointPillars decoding).

The heatmap cell is 0.32 m, so the regressed centre, size and height are coarse; the points under
each box locate the person better (measured in docs/detection.md)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import from_box_frame, points_in_box, to_box_frame


@dataclass(frozen=True)
class SortedPoints:
    """A frame's body points (xyz (N, 3), heights above the ground (N,)) sorted by x once, so that
    the points near a box are one `searchsorted` slice; shared by both refinements and every
    refiner pass of a frame (sorting is the costly part at ~60,000 points)."""
    xyz: np.ndarray
    height: np.ndarray

    @classmethod
    def of(cls, xyz: np.ndarray, height: np.ndarray) -> "SortedPoints":
        order = np.argsort(xyz[:, 0], kind="stable")
        return cls(xyz[order], height[order])

    def near(self, x: float, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """(xyz, height) of the points with |x - point x| <= reach."""
        lo, hi = np.searchsorted(self.xyz[:, 0], [x - reach, x + reach])
        return self.xyz[lo:hi], self.height[lo:hi]


def _dense_top(heights: np.ndarray, support: int = 3, gap: float = 0.1) -> float:
    """The highest point with `support` more points within `gap` metres below it: the top of
    the head, not a stray noise return above it (a head holds few points, so no percentile)."""
    ordered = np.sort(heights)[::-1]
    if len(ordered) <= support:
        return float(ordered[0])
    dense = np.flatnonzero(ordered[:-support] - ordered[support:] < gap)
    return float(ordered[dense[0]] if len(dense) else ordered[len(ordered) // 100])


def refine_boxes(found, cloud, ground_cut: float, margin: float, min_points: int = 20,
                 points: SortedPoints | None = None):
    """Point-based refinement of each detected box (`found`: Detections from the PreparedCloud
    `cloud`), keeping its yaw and score; returns new Detections.

    The body points under the box's BEV footprint (grown by 0.1 m) give, along the box's own axes,
    1-99 % trimmed extents: the centre moves to their middle, and l / w become the mean of the
    regressed and the point extents plus `margin` (visible points cover only the sides facing a
    sensor, so point extents alone are too small). Heights: bottom on the floor, top at the
    highest supported point under the box (`_dense_top`; points > 0.3 m above the regressed top
    are ignored). Boxes with
    fewer than `min_points` points keep their regressed values. `points`: the cloud's body points
    (height >= ground_cut) already sorted, when the caller has them."""
    if points is None:
        body = cloud.height >= ground_cut
        points = SortedPoints.of(cloud.xyz[body], cloud.height[body])
    boxes = found.boxes.copy()
    for k, box in enumerate(boxes):
        xyz, height = points.near(box[0], 0.5 * np.hypot(box[3], box[4]) + 0.1)
        footprint = box.copy()
        footprint[2], footprint[5] = 0.0, 1e9                  # a BEV test only
        inside = points_in_box(xyz, footprint, enlarge=0.1)
        bottom = float(cloud.ground.z_at(box[0], box[1]))
        regressed_top = box[2] + box[5] / 2 - bottom
        keep = inside & (height <= regressed_top + 0.3)
        if keep.sum() < min_points:
            continue
        local = to_box_frame(xyz[keep, :2].astype(np.float64), box[6], box[:2])
        u_lo, u_hi = np.percentile(local[:, 0], [1.0, 99.0])
        v_lo, v_hi = np.percentile(local[:, 1], [1.0, 99.0])
        mid_u, mid_v = (u_lo + u_hi) / 2, (v_lo + v_hi) / 2
        top = _dense_top(height[keep])
        boxes[k, :2] += from_box_frame(np.array([mid_u, mid_v]), box[6])
        boxes[k, 3] = (box[3] + u_hi - u_lo) / 2 + margin
        boxes[k, 4] = (box[4] + v_hi - v_lo) / 2 + margin
        boxes[k, 2], boxes[k, 5] = bottom + top / 2, top
    return type(found)(boxes, found.scores)
