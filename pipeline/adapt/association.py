"""Link 3D person boxes to each view's unordered 2D pose detections, without ground-truth ids.

One step serves every source of unlabelled data: simulated targets (the simulator's per-view
detection lists, with their misses, swaps and false positives), the LiCamPose importer and a
user's own captures. Per view, the cost of (box p, detection d) is

    cost = median over d's valid keypoints of the distance to the nearest projected anchor of p,
           divided by p's projected height in that view (so one gate fits near and far persons),

where p's anchors are its LiDAR points (the crop, subsampled) when it has at least `min_points`,
else a vertical line of points through the box (its centre axis, bottom to top). A point belongs
to one person (`owned_points`): where the (enlarged) crops of two neighbours overlap, each keeps
only the points nearer its own box centre, else the nearer person's points are anchors of both and
his detection fits both boxes equally (a two-view rig swapped 4 of 120 person-views that way). The Hungarian
algorithm (scipy.optimize.linear_sum_assignment) finds the cheapest one-to-one assignment among the
pairs with cost <= `max_cost` (the gate is applied before the assignment); other pairs stay unassigned, so a box that nobody detected gets a missing view (NaN, score 0)
and a false positive is linked to no box. Then, with three or more views, each view is re-linked
(`refine_passes` times) by the cost of its detections against the reprojection of each person's
skeleton triangulated from the person's other linked views (leave-one-out DLT): the anchors tell
people apart by where their points are, the skeletons by where their joints are, which separates
two persons standing side by side whose crops overlap. Last (`place_by_skeleton`), each box's
group of linked detections moves to the box its triangulated skeleton stands in, when that
assigns boxes and skeletons more closely: it undoes a swap of two neighbours' boxes that is
consistent over all views, which the per-view steps cannot see.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from sim.geometry import Camera
from sim.labels import keypoints_seen

_BIG = 1e6


@dataclass
class AssociationConfig:
    max_cost: float = 0.25        # gate on the normalised cost (fraction of the projected height)
    min_points: int = 5           # fewer LiDAR points: anchors from the box instead
    max_anchors: int = 256        # LiDAR points subsampled (evenly, deterministic) to this many
    min_keypoints: int = 4        # a detection with fewer valid keypoints is ignored
    # re-link every view by the reprojection of the person's skeleton triangulated from its other
    # views (leave-one-out), `refine_passes` times: two persons side by side have overlapping LiDAR
    # crops, so the anchor cost alone swaps their detections in ~10 % of the panoptic rig's views
    refine_passes: int = 2
    # then move each person's linked detections to the box its skeleton (triangulated from them)
    # stands in, when boxes and skeletons assign more closely that way (by more than place_margin_m
    # in all): two persons side by side can have their boxes swapped consistently in every view
    # (no link is then wrong, but each person's cube is the other's); measured on the panoptic
    # target test split: 2 of 75 persons in a box 0.44 m off (docs/adapt.md)
    place_by_skeleton: bool = True
    place_margin_m: float = 0.05

    def __post_init__(self):
        self.validate()

    def validate(self):
        if not self.max_cost > 0:
            raise ValueError(f"max_cost: must be > 0, got {self.max_cost}")
        if not (isinstance(self.refine_passes, int) and self.refine_passes >= 0):
            raise ValueError(f"refine_passes: must be an integer >= 0, got {self.refine_passes!r}")
        if not self.place_margin_m >= 0:
            raise ValueError(f"place_margin_m: must be >= 0, got {self.place_margin_m}")
        for k in ("min_points", "max_anchors", "min_keypoints"):
            if getattr(self, k) < 1:
                raise ValueError(f"{k}: must be >= 1, got {getattr(self, k)}")


def box_anchors(box, points: np.ndarray | None, cfg: AssociationConfig) -> np.ndarray:
    """3D anchor points (n, 3) standing for one person: its LiDAR points or its box's axis."""
    pts = np.zeros((0, 3)) if points is None else np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(1)]
    if len(pts) >= cfg.min_points:
        if len(pts) > cfg.max_anchors:
            pts = pts[np.linspace(0, len(pts) - 1, cfg.max_anchors).round().astype(int)]
        return pts
    cx, cy, cz, _, _, h = (float(v) for v in np.asarray(box, np.float64)[:6])
    z = cz + np.linspace(-h / 2, h / 2, 16)
    return np.stack([np.full_like(z, cx), np.full_like(z, cy), z], 1)


def owned_points(boxes, crops_points):
    """Each box's crop points (list of (n, 3) or None) less those nearer (bird's eye) to another
    box's centre than to its own: the enlarged crops of two persons side by side share points, and a shared point
    is an anchor of the wrong person in one of them. None stays None."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 7)
    if crops_points is None or len(boxes) < 2:
        return crops_points
    out = []
    for p, pts in enumerate(crops_points):
        if pts is None:
            out.append(None)
            continue
        pts = np.asarray(pts, np.float64).reshape(-1, 3)
        d = np.linalg.norm(pts[:, None, :2] - boxes[None, :, :2], axis=-1)      # (n, P)
        own = d[:, p].copy()
        d[:, p] = np.inf
        out.append(pts[own <= d.min(1)])     # a tie keeps the point in both
    return out


def _box_height_px(box, cam: Camera) -> float:
    cx, cy, cz, _, _, h = (float(v) for v in np.asarray(box, np.float64)[:6])
    uv, depth = cam.project(np.array([[cx, cy, cz - h / 2], [cx, cy, cz + h / 2]]))
    if not (depth > 0).all() or not np.isfinite(uv).all():
        return np.nan
    return float(max(np.linalg.norm(uv[1] - uv[0]), 1.0))


def association_costs(boxes, crops_points, camera: Camera, detections: np.ndarray,
                      cfg: AssociationConfig | None = None) -> np.ndarray:
    """(P, D) normalised costs of boxes (P, 7) against one view's detections (D, K, 3); _BIG where
    the box is behind the camera or the detection has too few keypoints."""
    cfg = cfg or AssociationConfig()
    boxes = np.asarray(boxes, np.float64).reshape(-1, 7)
    dets = np.asarray(detections, np.float64).reshape(-1, detections.shape[-2] if len(detections) else 15, 3)
    cost = np.full((len(boxes), len(dets)), _BIG)
    if not len(boxes) or not len(dets):
        return cost
    ok = keypoints_seen(dets)
    for p, box in enumerate(boxes):
        height = _box_height_px(box, camera)
        if not np.isfinite(height):
            continue
        uv, depth = camera.project(box_anchors(box, None if crops_points is None else crops_points[p], cfg))
        uv = uv[(depth > 0) & np.isfinite(uv).all(1)]
        if not len(uv):
            continue
        for d in range(len(dets)):
            if ok[d].sum() < cfg.min_keypoints:
                continue
            kp = dets[d, ok[d], :2]
            nearest = np.sqrt(((kp[:, None, :] - uv[None, :, :]) ** 2).sum(-1).min(1))
            cost[p, d] = float(np.median(nearest)) / height
    return cost


def associate(boxes, crops_points, cameras: list[Camera], detections_per_view,
              cfg: AssociationConfig | None = None, num_joints: int = 15):
    """det2d (P, V, K, 3) for boxes (P, 7) from each view's unordered detections
    (`detections_per_view[v]`: (D_v, K, 3) [u, v, score], NaN / score 0 where a joint is missed),
    and the index (P, V) of the detection linked to each box (-1: none). `crops_points[p]` are the
    LiDAR points of box p (or None: anchors from the box)."""
    cfg = cfg or AssociationConfig()
    boxes = np.asarray(boxes, np.float64).reshape(-1, 7)
    if len(detections_per_view) != len(cameras):
        raise ValueError(f"detections: {len(detections_per_view)} views of detections for {len(cameras)} cameras")
    P, V = len(boxes), len(cameras)
    det2d = np.full((P, V, num_joints, 3), np.nan)
    det2d[..., 2] = 0.0
    link = np.full((P, V), -1, dtype=np.int64)
    views = [np.asarray(d, np.float64).reshape(-1, num_joints, 3) for d in detections_per_view]
    anchors_points = owned_points(boxes, crops_points)
    gates = {}
    for v, (cam, dets) in enumerate(zip(cameras, views)):
        if not len(dets) or not P:
            continue
        gate = association_costs(boxes, anchors_points, cam, dets, cfg)
        # gate first: with finite costs for far pairs the optimum could trade a good match for
        # two poor ones (a box without detection taking another's); gated pairs all cost _BIG, so
        # the assignment maximises the number of admissible links, then minimises their cost
        gated = np.where(gate <= cfg.max_cost, gate, _BIG)
        rows, cols = linear_sum_assignment(gated)
        for p, d in zip(rows, cols):
            if gate[p, d] <= cfg.max_cost:
                det2d[p, v] = dets[d]
                link[p, v] = d
        gates[v] = gate
    refine_links(boxes, cameras, views, det2d, link, gates, cfg)
    if cfg.place_by_skeleton:
        det2d, link = place_by_skeleton(boxes, cameras, det2d, link, cfg.place_margin_m)
    return det2d, link


def skeleton_position(cameras, det2d) -> np.ndarray:
    """(2,) bird's-eye centre of the skeleton triangulated (DLT, undistorted) from one person's
    2D detections (V, K, 3); NaN where fewer than three joints come out."""
    from pipeline.baselines.dlt import triangulate_joints

    X = triangulate_joints(cameras, det2d)
    X = X[np.isfinite(X).all(1)]
    return X.mean(0)[:2] if len(X) >= 3 else np.full(2, np.nan)


def skeleton_positions(cameras, det2d, link) -> np.ndarray:
    """(P, 2) skeleton_position of each box's linked detections; NaN where fewer than two views
    are linked."""
    pos = np.full((len(det2d), 2), np.nan)
    for p in range(len(det2d)):
        if int((link[p] >= 0).sum()) >= 2:
            pos[p] = skeleton_position(cameras, det2d[p])
    return pos


def place_by_skeleton(boxes, cameras, det2d, link, margin_m: float = 0.05):
    """(det2d, link) with each box's group of linked detections moved to the box its skeleton
    stands in: the groups with a skeleton (skeleton_positions) and the boxes that hold them or no
    link at all are assigned one to one by the bird's-eye distance from skeleton to box centre
    (Hungarian), and the new assignment is taken only when it is shorter in all by more than
    `margin_m`. Boxes left without a group get no detections."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 7)
    pos = skeleton_positions(cameras, det2d, link)
    groups = np.isfinite(pos).all(1).nonzero()[0]
    free = (link < 0).all(1).nonzero()[0]
    targets = np.concatenate([groups, free])
    if len(groups) < 2 and not (len(groups) and len(free)):
        return det2d, link
    cost = np.linalg.norm(pos[groups][:, None] - boxes[targets][None, :, :2], axis=-1)   # (G, T)
    rows, cols = linear_sum_assignment(cost)
    now = float(np.linalg.norm(pos[groups] - boxes[groups, :2], axis=-1).sum())
    if not cost[rows, cols].sum() < now - margin_m or np.array_equal(targets[cols], groups[rows]):
        return det2d, link
    new_det2d, new_link = det2d.copy(), link.copy()
    new_det2d[groups], new_link[groups] = np.nan, -1
    new_det2d[groups, ..., 2] = 0.0
    new_det2d[targets[cols]] = det2d[groups[rows]]
    new_link[targets[cols]] = link[groups[rows]]
    return new_det2d, new_link


def refine_links(boxes, cameras, views, det2d, link, gates: dict, cfg: AssociationConfig) -> None:
    """Re-link each view (in place: det2d (P, V, K, 3), link (P, V)) by the reprojection of every
    person's skeleton triangulated from its other linked views, among the pairs the anchor gate
    admits (`gates[v]`: (P, D_v) anchor costs); up to `cfg.refine_passes` passes, stopping when a
    pass changes nothing. Needs three or more views (two give no leave-one-out triangulation)."""
    P = len(boxes)
    for _ in range(cfg.refine_passes if len(cameras) >= 3 else 0):
        changed = False
        for v, gate in gates.items():
            cost = _reprojection_costs(boxes, cameras, views[v], det2d, link, v, gate, cfg)
            gated = np.where(gate <= cfg.max_cost, cost, _BIG)
            rows, cols = linear_sum_assignment(gated)
            new = np.full(P, -1, dtype=np.int64)
            for p, d in zip(rows, cols):
                if gate[p, d] <= cfg.max_cost:
                    new[p] = d
            if (new != link[:, v]).any():
                changed = True
                link[:, v] = new
                det2d[:, v] = np.nan
                det2d[:, v, :, 2] = 0.0
                det2d[new >= 0, v] = views[v][new[new >= 0]]
        if not changed:
            break


def _reprojection_costs(boxes, cameras, dets, det2d, link, v, gate, cfg) -> np.ndarray:
    """(P, D) costs of view v's detections: the median distance of their keypoints to the
    reprojection of each person's skeleton triangulated from its other linked views, over the
    person's projected height; the gate's value where fewer than two other views are linked or too
    few joints compare."""
    from pipeline.baselines.dlt import triangulate_joints

    cost = np.array(gate, dtype=np.float64)
    ok_det = keypoints_seen(dets)
    for p in range(len(boxes)):
        others = [u for u in range(len(cameras)) if u != v and link[p, u] >= 0]
        height = _box_height_px(boxes[p], cameras[v])
        if len(others) < 2 or not np.isfinite(height):
            continue
        X = triangulate_joints([cameras[u] for u in others], det2d[p, others])
        uv, depth = cameras[v].project(np.nan_to_num(X))
        seen = np.isfinite(X).all(1) & (depth > 0) & np.isfinite(uv).all(1)
        for d in range(len(dets)):
            ok = seen & ok_det[d]
            if gate[p, d] >= _BIG or ok.sum() < cfg.min_keypoints:
                continue
            cost[p, d] = float(np.median(np.linalg.norm(dets[d, ok, :2] - uv[ok], axis=-1))) / height
    return cost
