"""Point support of a detected box: a person is seen by the sensor inside the box, and stands on
legs. A check of each PointPillars box against the points it is read from (`detect.support`),
after the point-based refinement and before the box refiner (which so never changes which boxes
there are).

Why (docs/detection.md, "Across rigs"): the detector trained across rigs still gives confident
boxes on two person-sized static props that the static-background model keeps (they are too
small for its extent rule, and a person standing still looks as static over a few seconds):
* a lamp disc hanging at 2.1 m is read as a head, and the box is put *under* it, from the floor
  to ~1.5 m, where there is nothing: the box holds no point of its own (every such box on the test
  rigs: 0 points; every true person: >= 70);
* a monitor on a thin pole: a 1.9 m tall box whose points between 0.3 and 1.0 m above the floor
  are the pole, 5-9 cm across, where a person's legs and hips span >= 20 cm (every true person of
  the test rigs).

Two tests per box, from the frame's body points (height above the fitted ground >= ground_cut):
1. `min_points`: the body points inside the box itself (its footprint, from its bottom to its top
   height, + `margin`) must number at least this many;
2. no thin stem under a wider top: of the body points under the box's footprint (+ `margin`),
   those at heights within `leg_band` (legs and hips) are rejected as a stem when there are at
   least `leg_min_points` of them, they are less than `min_leg_width` across (5-95 % extent along
   their main horizontal axis), and the points above the band (over the footprint, up to the
   detector's height range) are at least as many and at least twice as wide. With fewer points in the band (legs hidden by a table, a
   bench or another person; a person sitting behind a desk) the test makes no decision, and a
   sliver of a person seen alone (at the edge of a sensor's field of view: nothing above it) is
   no stem: only a *visible* thin support under a wide top rejects a box.
Nothing here depends on a rig's layout, the props' positions or the sensor: heights are above the
fitted ground, widths are metric, and the thresholds sit far from what people measure (measured:
docs/detection.md).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from sim.geometry import to_box_frame

from .config import SupportConfig
from .refine import SortedPoints


def support_features(boxes: np.ndarray, points: SortedPoints, z_at: Callable, cfg: SupportConfig,
                     lazy: bool = False) -> np.ndarray:
    """(K, 5) per box: body points inside the box; under its footprint, the body points in the leg
    band and its width (m), the points above the band and their width (widths NaN with fewer than 3
    points). `points`: the frame's body points and heights above the ground (the detector's crop).
    `lazy`: skip the widths that cannot change `supported`'s decision (a band with fewer than
    `leg_min_points` points, the top over a band that is not thin; left NaN)."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 7)
    out = np.zeros((len(boxes), 5))
    out[:, [2, 4]] = np.nan
    band_lo, band_hi = cfg.leg_band
    for k, box in enumerate(boxes):
        reach = 0.5 * np.hypot(box[3], box[4]) + cfg.margin
        xyz, height = points.near(box[0], reach)
        near_y = np.abs(xyz[:, 1] - box[1]) <= reach       # the x slice spans the whole range in y
        xyz, height = xyz[near_y], height[near_y]
        if not len(xyz):
            continue
        local = to_box_frame(xyz[:, :2].astype(np.float64), box[6], box[:2])
        foot = ((np.abs(local[:, 0]) <= box[3] / 2 + cfg.margin)
                & (np.abs(local[:, 1]) <= box[4] / 2 + cfg.margin))
        if not foot.any():
            continue
        floor = float(z_at(box[0], box[1]))
        bottom, top = box[2] - box[5] / 2 - floor, box[2] + box[5] / 2 - floor
        xy, h = xyz[foot, :2], height[foot]
        out[k, 0] = np.count_nonzero((h >= bottom - cfg.margin) & (h <= top + cfg.margin))
        # above the band: everything over the footprint, not only up to the box's top (the
        # point-refined top of a prop may cut its wide part off)
        for col, part in ((1, (h >= band_lo) & (h <= band_hi)), (3, h > band_hi)):
            out[k, col] = np.count_nonzero(part)
            if lazy and not (out[k, 1] >= cfg.leg_min_points and (col == 1 or out[k, 2] < cfg.min_leg_width)):
                break
            if out[k, col] >= 3:
                out[k, col + 1] = _main_axis_extent(xy[part])
    return out


def _main_axis_extent(xy: np.ndarray) -> float:
    """5-95 % extent of bird's-eye points along their principal axis (the widest direction; a
    thin pole is thin whichever way it is seen, a pair of legs or hips is wide along one axis)."""
    xy = xy.astype(np.float64) - xy.mean(axis=0)
    cov = xy.T @ xy / max(len(xy) - 1, 1)
    _, vectors = np.linalg.eigh(cov)
    along = xy @ vectors[:, -1]
    lo, hi = np.percentile(along, [5.0, 95.0])
    return float(hi - lo)


def supported(boxes: np.ndarray, points: SortedPoints, z_at: Callable, cfg: SupportConfig) -> np.ndarray:
    """Boolean mask of the boxes that pass both tests (all True when `cfg.enabled` is false)."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 7)
    if not cfg.enabled or not len(boxes):
        return np.ones(len(boxes), bool)
    inside, band_points, band_width, upper_points, upper_width = support_features(boxes, points, z_at, cfg,
                                                                                  lazy=True).T
    # a thin stem under a wider, fuller top (NaN widths compare False: no decision)
    stem = ((band_points >= cfg.leg_min_points) & (band_width < cfg.min_leg_width)
            & (upper_points >= band_points) & (upper_width >= 2 * band_width))
    return (inside >= cfg.min_points) & ~stem
