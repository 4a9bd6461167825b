"""Non-learned person detector: ground removal + Euclidean clustering + box fit + size filter.

Euclidean clustering = single-linkage components of the graph joining points closer than
`cluster_radius` (scipy cKDTree pairs + connected components), run on the points higher than
`body_min_height` above the ground (upper bodies), so a person touching a bench or a bag is not
merged with it; the box then takes every non-ground point under that footprint (legs, feet). Box yaw = the minimum-area BEV
rectangle over 0..90 degrees; the box spans from the ground plane to the cluster's top."""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from sim.geometry import from_box_frame, points_in_box, to_box_frame

from .config import ClusterConfig
from .ground import GroundPlane, estimate_ground, sanitize_points

_YAW_STEPS = np.radians(np.arange(0.0, 90.0, 5.0))


def euclidean_clusters(points: np.ndarray, radius: float) -> np.ndarray:
    """Cluster label per point (0..K-1).

    Dense clouds are first reduced to one representative per cell of side radius/4 (clustering
    cost grows with the number of close pairs); each point takes its cell's label, which changes
    the linkage distance by at most the cell diagonal (0.43 radius)."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    cell = radius / 4
    cells = np.floor(points / cell).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    reps = points[first]
    pairs = cKDTree(reps).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(reps), len(reps)))
    _, labels = connected_components(graph, directed=False)
    return labels[inverse.reshape(-1)]


def fit_box(points: np.ndarray, ground_z: float, margin: float = 0.0,
            trim_percent: float = 1.0) -> np.ndarray:
    """(7,) box around a cluster: min-area yaw, from the ground (or the lowest point if below) to the top."""
    xy = points[:, :2].astype(np.float64)
    centre = xy.mean(axis=0)
    d = xy - centre
    trim = (trim_percent, 100 - trim_percent) if len(xy) >= 50 else (0, 100)
    # yaw search on at most 256 evenly strided points (the percentiles over all angles dominate
    # the cost otherwise); the extents at the chosen yaw use every point
    sub = d[:: max(1, len(d) // 256)]
    local = to_box_frame(sub[:, None, :], _YAW_STEPS)       # (n, angles, 2): along the heading, across
    u, v = local[..., 0], local[..., 1]
    # trimmed extents: a few stray points (noise, a neighbour's hand) must not inflate the box
    u_lo, u_hi = np.percentile(u, trim, axis=0)
    v_lo, v_hi = np.percentile(v, trim, axis=0)
    k = int(np.argmin((u_hi - u_lo) * (v_hi - v_lo)))
    yaw = _YAW_STEPS[k]
    local = to_box_frame(d, yaw)
    (u_lo, u_hi), (v_lo, v_hi) = np.percentile(local[:, 0], trim), np.percentile(local[:, 1], trim)
    mid_u, mid_v = (u_hi + u_lo) / 2, (v_hi + v_lo) / 2
    cx, cy = from_box_frame(np.array([mid_u, mid_v]), yaw, centre)
    bottom = min(ground_z, float(points[:, 2].min()))
    top = float(np.percentile(points[:, 2], 100 - trim_percent)) if len(points) >= 50 else float(points[:, 2].max())
    return np.array([cx, cy, (bottom + top) / 2, u_hi - u_lo + 2 * margin, v_hi - v_lo + 2 * margin,
                     top - bottom + margin, yaw])


def detect_clusters(points, intensity=None, cfg: ClusterConfig | None = None, *,
                    ground: GroundPlane | None = None, xy_range=None, seed: int = 0):
    """Person boxes (K, 7) float64 and scores (K,) in [0, 1] from one merged cloud.

    `xy_range` = ((xmin, xmax), (ymin, ymax)) crops the cloud first (None: no crop)."""
    cfg = (cfg or ClusterConfig()).validate()
    points, _ = sanitize_points(points, intensity)
    if xy_range is not None:
        (x0, x1), (y0, y1) = xy_range
        keep = (points[:, 0] >= x0) & (points[:, 0] < x1) & (points[:, 1] >= y0) & (points[:, 1] < y1)
        points = points[keep]
    empty = np.zeros((0, 7)), np.zeros(0)
    if len(points) == 0:
        return empty
    ground = ground or estimate_ground(points, seed=seed)
    height = ground.height(points)
    above = (height > cfg.ground_threshold) & (height < cfg.max_height + 0.5)
    candidates, cand_height = points[above], height[above]
    body = cand_height >= cfg.body_min_height
    if body.sum() < cfg.min_points:
        return empty
    body_points, body_height = candidates[body], cand_height[body]
    labels = euclidean_clusters(body_points, cfg.cluster_radius)
    counts = np.bincount(labels)
    boxes, scores = [], []
    for label in np.flatnonzero(counts >= cfg.min_points):
        members = labels == label
        top = float(body_height[members].max())
        if not cfg.min_height <= top <= cfg.max_height:
            continue
        # the body cluster's footprint, then every non-ground point under it (legs, feet)
        first = fit_box(body_points[members], 0.0)
        first[2], first[5] = 0.0, 1e9                       # infinite in z: a BEV test only
        under = points_in_box(candidates, first, enlarge=0.1) & (cand_height <= top)
        person, person_height = candidates[under], cand_height[under]
        if person_height.min() > cfg.max_bottom:        # floating: not standing on the floor
            continue
        centre_xy = person[:, :2].mean(axis=0)
        box = fit_box(person, float(ground.z_at(*centre_xy)), cfg.box_margin)
        if not (cfg.min_footprint <= max(box[3], box[4]) <= cfg.max_footprint):
            continue
        boxes.append(box)
        # more points and a typical standing height rank higher
        scores.append((1.0 - np.exp(-len(person) / 50.0)) * np.exp(-((top - 1.7) / 0.5) ** 2))
    if not boxes:
        return empty
    order = np.argsort(-np.array(scores), kind="stable")
    return np.array(boxes)[order], np.array(scores)[order]
