"""Exact rotated-box overlap (boxes (cx, cy, cz, l, w, h, yaw), yaw about +z) and rotated-BEV NMS.

BEV intersection = area of the convex polygon obtained by clipping one rectangle by the other
(Sutherland-Hodgman); 3D intersection = BEV intersection x overlap of the z intervals."""
from __future__ import annotations

import numpy as np

from sim.geometry import rotation_z


def bev_corners(box) -> np.ndarray:
    """(4, 2) counter-clockwise corners of a box's bird's-eye rectangle."""
    cx, cy, _, length, width, _, yaw = (float(v) for v in box[:7])
    local = np.array([[length, width], [-length, width], [-length, -width], [length, -width]]) / 2
    local = local[[2, 3, 0, 1]]        # start at (-l, -w) so the order is counter-clockwise
    return local @ rotation_z(yaw)[:2, :2].T + np.array([cx, cy])


def polygon_area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def clip_polygon(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of `subject` inside the convex counter-clockwise `clip`."""
    output = list(subject)
    for i in range(len(clip)):
        if not output:
            break
        a, b = clip[i], clip[(i + 1) % len(clip)]
        edge = b - a

        def side(p):      # > 0 on the left of a->b, i.e. inside for a counter-clockwise clip
            return edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0])

        points, output = output, []
        for j in range(len(points)):
            p, q = points[j], points[(j + 1) % len(points)]
            sp, sq = side(p), side(q)
            if sp >= 0:
                output.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                output.append(p + t * (q - p))
    return np.array(output).reshape(-1, 2)


def bev_intersection(box_a, box_b) -> float:
    # far-apart boxes: skip clipping (most pairs in a scene)
    reach = 0.5 * (np.hypot(box_a[3], box_a[4]) + np.hypot(box_b[3], box_b[4]))
    if np.hypot(box_a[0] - box_b[0], box_a[1] - box_b[1]) >= reach:
        return 0.0
    return polygon_area(clip_polygon(bev_corners(box_a), bev_corners(box_b)))


def iou_matrix(boxes_a, boxes_b, mode: str = "3d") -> np.ndarray:
    """(A, B) IoU between two box sets; mode '3d' (volume) or 'bev' (bird's-eye area)."""
    if mode not in ("3d", "bev"):
        raise ValueError(f"mode: must be '3d' or 'bev', got {mode!r}")
    boxes_a = np.asarray(boxes_a, dtype=np.float64).reshape(-1, 7)
    boxes_b = np.asarray(boxes_b, dtype=np.float64).reshape(-1, 7)
    out = np.zeros((len(boxes_a), len(boxes_b)))
    for i, a in enumerate(boxes_a):
        for j, b in enumerate(boxes_b):
            inter = bev_intersection(a, b)
            if inter <= 0:
                continue
            area_a, area_b = a[3] * a[4], b[3] * b[4]
            if mode == "bev":
                out[i, j] = inter / (area_a + area_b - inter)
                continue
            z_overlap = min(a[2] + a[5] / 2, b[2] + b[5] / 2) - max(a[2] - a[5] / 2, b[2] - b[5] / 2)
            if z_overlap <= 0:
                continue
            inter3 = inter * z_overlap
            out[i, j] = inter3 / (area_a * a[5] + area_b * b[5] - inter3)
    return out


def rotated_nms(boxes, scores, iou_threshold: float) -> np.ndarray:
    """Indices of the boxes kept by greedy NMS on rotated BEV IoU, highest score first."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    for idx in order:
        if keep and iou_matrix(boxes[idx:idx + 1], boxes[keep], "bev").max() > iou_threshold:
            continue
        keep.append(int(idx))
    return np.array(keep, dtype=np.int64)
