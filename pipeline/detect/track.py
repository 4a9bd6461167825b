"""Multi-person tracking of detected boxes: constant-velocity prediction + Hungarian matching on
BEV centre distance with a gate; track birth (confirmed after `min_hits` matches) and death (after
`max_misses` frames without a match). Metrics: CLEAR-MOT (MOTA, id switches) and IDF1."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment


def gated_assignment(cost: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """One-to-one (row, column) pairs minimising the total cost (Hungarian), pairs whose cost
    exceeds `gate` dropped (they are never preferred over leaving both unmatched)."""
    cost = np.asarray(cost, dtype=np.float64)
    if cost.size == 0:
        return []
    rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, 1e6))
    return [(int(r), int(c)) for r, c in zip(rows, cols) if cost[r, c] <= gate]


def match_boxes(det_boxes: np.ndarray, gt_boxes: np.ndarray, max_dist: float) -> list[tuple[int, int]]:
    """One-to-one (detection, ground truth) pairs by bird's-eye centre distance <= `max_dist` m."""
    det_boxes, gt_boxes = np.asarray(det_boxes).reshape(-1, 7), np.asarray(gt_boxes).reshape(-1, 7)
    dist = np.linalg.norm(det_boxes[:, None, :2] - gt_boxes[None, :, :2], axis=-1)
    return gated_assignment(dist, max_dist)


@dataclass
class TrackerConfig:
    gate: float = 1.0             # m; a detection farther than this from a prediction is not matched
    min_hits: int = 2             # matches before a new track is reported
    max_misses: int = 3           # frames a track survives unmatched (coasting on its velocity)
    velocity_smoothing: float = 0.5   # weight of the newest velocity measurement
    min_score: float = 0.0        # detections below this score are ignored

    def validate(self) -> "TrackerConfig":
        if not self.gate > 0:
            raise ValueError(f"track.gate: must be > 0, got {self.gate}")
        if self.min_hits < 1:
            raise ValueError(f"track.min_hits: must be >= 1, got {self.min_hits}")
        if self.max_misses < 0:
            raise ValueError(f"track.max_misses: must be >= 0, got {self.max_misses}")
        if not 0 < self.velocity_smoothing <= 1:
            raise ValueError(f"track.velocity_smoothing: must be in (0, 1], got {self.velocity_smoothing}")
        return self


@dataclass
class Track:
    track_id: int
    box: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    hits: int = 1
    misses: int = 0


class Tracker:
    """`tracker.update(boxes, scores, dt) -> (boxes (K,7), track_ids (K,))` for confirmed tracks
    matched in this frame."""

    def __init__(self, cfg: TrackerConfig | None = None):
        self.cfg = (cfg or TrackerConfig()).validate()
        self.tracks: list[Track] = []
        self._next_id = 0

    def update(self, boxes, scores=None, dt: float = 0.1):
        if dt <= 0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
        if scores is not None:
            boxes = boxes[np.asarray(scores).reshape(-1) >= self.cfg.min_score]
        predicted = np.array([t.box[:2] + t.velocity * dt for t in self.tracks]).reshape(-1, 2)
        matches: list[tuple[int, int]] = []
        if len(self.tracks) and len(boxes):
            cost = np.linalg.norm(predicted[:, None, :] - boxes[None, :, :2], axis=2)
            matches = gated_assignment(cost, self.cfg.gate)
        matched_tracks = {r for r, _ in matches}
        matched_dets = {c for _, c in matches}
        out_boxes, out_ids = [], []
        a = self.cfg.velocity_smoothing
        for r, c in matches:
            track = self.tracks[r]
            measured = (boxes[c, :2] - track.box[:2]) / dt
            track.velocity = measured if track.hits == 1 else a * measured + (1 - a) * track.velocity
            track.box = boxes[c].copy()
            track.hits += 1
            track.misses = 0
            if track.hits >= self.cfg.min_hits:
                out_boxes.append(track.box)
                out_ids.append(track.track_id)
        survivors = []
        for r, track in enumerate(self.tracks):
            if r not in matched_tracks:
                track.misses += 1
                track.box = track.box.copy()
                track.box[:2] = predicted[r]           # coast on the motion model
                if track.misses > self.cfg.max_misses:
                    continue
            survivors.append(track)
        self.tracks = survivors
        for c in range(len(boxes)):
            if c not in matched_dets:
                self.tracks.append(Track(self._next_id, boxes[c].copy()))
                if self.cfg.min_hits <= 1:
                    out_boxes.append(boxes[c].copy())
                    out_ids.append(self._next_id)
                self._next_id += 1
        return np.array(out_boxes).reshape(-1, 7), np.array(out_ids, dtype=np.int64)


def track_sequence(detections, cfg: TrackerConfig | None = None, dt: float = 0.1):
    """Run a tracker over per-frame (boxes, scores); returns per-frame (boxes, track_ids)."""
    tracker = Tracker(cfg)
    return [tracker.update(boxes, scores, dt) for boxes, scores in detections]


@dataclass
class TrackingMetrics:
    mota: float
    idf1: float
    id_switches: int
    false_positives: int
    misses: int
    num_gt: int


def _distance(a, b):
    return np.linalg.norm(np.asarray(a)[:, None, :2] - np.asarray(b)[None, :, :2], axis=2)


def tracking_metrics(gt_frames, pred_frames, threshold: float = 0.5) -> TrackingMetrics:
    """gt_frames / pred_frames: per frame (positions or boxes (n, >=2), ids (n,)).

    CLEAR-MOT: per frame, correspondences of the previous frame are kept while within `threshold`
    (m, BEV centre distance), the rest are assigned by Hungarian matching; an id switch is a gt
    person matched to a different track id than at its last match. MOTA = 1 - (FN + FP + IDSW) / GT.
    IDF1: one global gt-id <-> track-id assignment maximising frames matched within `threshold`;
    IDF1 = 2 IDTP / (num gt + num predictions)."""
    gt_frames, pred_frames = list(gt_frames), list(pred_frames)
    if len(gt_frames) != len(pred_frames):
        raise ValueError(f"pred_frames: {len(pred_frames)} frames but gt_frames has {len(gt_frames)}")
    last_match: dict[int, int] = {}
    current: dict[int, int] = {}
    fp = fn = idsw = num_gt = num_pred = 0
    pair_counts: dict[tuple[int, int], int] = {}
    gt_ids_all, pred_ids_all = set(), set()
    for (g_pos, g_ids), (p_pos, p_ids) in zip(gt_frames, pred_frames):
        g_pos = np.asarray(g_pos, dtype=np.float64).reshape(len(g_ids), -1) if len(g_ids) else np.zeros((0, 2))
        p_pos = np.asarray(p_pos, dtype=np.float64).reshape(len(p_ids), -1) if len(p_ids) else np.zeros((0, 2))
        g_ids, p_ids = [int(i) for i in g_ids], [int(i) for i in p_ids]
        num_gt += len(g_ids)
        num_pred += len(p_ids)
        gt_ids_all.update(g_ids), pred_ids_all.update(p_ids)
        dist = _distance(g_pos, p_pos) if len(g_ids) and len(p_ids) else np.zeros((len(g_ids), len(p_ids)))
        # IDF1 bookkeeping: every (gt, pred) pair within threshold in this frame
        for gi, pi in zip(*np.nonzero(dist <= threshold)):
            key = (g_ids[gi], p_ids[pi])
            pair_counts[key] = pair_counts.get(key, 0) + 1
        matched_g, matched_p, frame_match = set(), set(), {}
        for gi, gid in enumerate(g_ids):        # keep last frame's correspondences when valid
            pid = current.get(gid)
            if pid is not None and pid in p_ids:
                pi = p_ids.index(pid)
                if pi not in matched_p and dist[gi, pi] <= threshold:
                    matched_g.add(gi), matched_p.add(pi)
                    frame_match[gid] = pid
        free_g = [i for i in range(len(g_ids)) if i not in matched_g]
        free_p = [i for i in range(len(p_ids)) if i not in matched_p]
        if free_g and free_p:
            for r, c in gated_assignment(dist[np.ix_(free_g, free_p)], threshold):
                gi, pi = free_g[r], free_p[c]
                matched_g.add(gi), matched_p.add(pi)
                frame_match[g_ids[gi]] = p_ids[pi]
        for gid, pid in frame_match.items():
            if gid in last_match and last_match[gid] != pid:
                idsw += 1
            last_match[gid] = pid
        current = frame_match
        fn += len(g_ids) - len(matched_g)
        fp += len(p_ids) - len(matched_p)
    mota = 1.0 - (fn + fp + idsw) / num_gt if num_gt else 0.0
    idtp = 0
    if pair_counts:
        gl, pl = sorted(gt_ids_all), sorted(pred_ids_all)
        weight = np.zeros((len(gl), len(pl)))
        gidx, pidx = {g: i for i, g in enumerate(gl)}, {p: i for i, p in enumerate(pl)}
        for (g, p), n in pair_counts.items():
            weight[gidx[g], pidx[p]] = n
        rows, cols = linear_sum_assignment(-weight)
        idtp = int(weight[rows, cols].sum())
    idf1 = 2 * idtp / (num_gt + num_pred) if num_gt + num_pred else 0.0
    return TrackingMetrics(mota=mota, idf1=idf1, id_switches=idsw, false_positives=fp, misses=fn,
                           num_gt=num_gt)
