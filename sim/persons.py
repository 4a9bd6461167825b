"""Per-person samples: the one sample type of the pose stages, and the one builder of them.

The contract between detection and pose estimation (DESIGN.md section 7): for each person box, the
points inside the (slightly enlarged) box; the pose cube is centred at the centre of the
axis-aligned bounding box of those points (not the box centre), as in LiCamPose. Boxes are
(cx, cy, cz, l, w, h, yaw): centre, length along the heading, width, height, yaw about z.

`build_person_samples` assembles PersonSamples from a frame's data, fed by ground-truth boxes,
detector boxes, or per-person clouds; the pose stages (pipeline.pose.samples.samples_from_frame),
inference (pipeline.pose.infer) and adaptation's label-free path (pipeline.adapt.data) call it.
The dataset reader (sim.dataset.SimDataset.persons) crops with `person_crops` itself: its samples
keep the stored float32 points, where the builder works in float64. It lives in sim so that the
dataset reader needs nothing from pipeline/.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.geometry import Camera, points_in_box


@dataclass
class PersonSample:
    points: np.ndarray                 # (n, 3) world points of this person's crop (n may be 0)
    center: np.ndarray                 # (3,) cube centre
    cameras: list[Camera]
    det2d: np.ndarray                  # (V, 15, 3) [u, v, score]; NaN / score 0 when missing
    joints15: np.ndarray | None = None  # (15, 3) ground truth, metres
    person_id: int = -1
    frame_index: int = -1
    meta: dict = field(default_factory=dict)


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


def build_person_samples(cameras: list[Camera], det2d, points=None, boxes=None, person_points=None,
                         joints15=None, person_ids=None, frame_index: int = -1, enlarge: float = 0.2,
                         box_jitter: float = 0.0, rng: np.random.Generator | None = None,
                         place=None) -> tuple[list[PersonSample | None], list[str]]:
    """One PersonSample per person of one frame (None where it cannot be placed) and a note each.

    det2d (P, V, 15, 3) full-resolution [u, v, score] (NaN / score 0 where missing); the cube of
    person p is placed, in this order, by: `person_points[p]` (a per-person cloud, as LiCamPose
    ships them; its points are the sample's), else `boxes[p]` (ground-truth or detector boxes
    (P, 7), cropping the scene cloud `points` with `enlarge`), else the box centre when the box
    holds no points, else `place(p)` (a centre or None, e.g. triangulated 2D detections).
    `box_jitter` (m, std) perturbs box centres by `rng` (training crops as imperfect as a
    detector's). joints15 (P, 15, 3) labels or None; person_ids (P,) default 0..P-1; each sample
    records its box in meta["box"]."""
    det2d = np.asarray(det2d, dtype=np.float64)
    if det2d.ndim != 4 or det2d.shape[1:] != (len(cameras), 15, 3):
        raise ValueError(f"det2d: expected (P, {len(cameras)}, 15, 3), got {det2d.shape}")
    P = det2d.shape[0]
    ids = list(range(P)) if person_ids is None else [int(i) for i in person_ids]
    if len(ids) != P:
        raise ValueError(f"person_ids: {len(ids)} ids for {P} persons")
    scene = np.zeros((0, 3)) if points is None else np.asarray(points, dtype=np.float64).reshape(-1, 3)
    crops = None
    if boxes is not None:
        boxes = np.array(boxes, dtype=np.float64).reshape(-1, 7)
        if len(boxes) != P:
            raise ValueError(f"boxes: {len(boxes)} boxes for {P} persons")
        if box_jitter > 0:
            rng = rng or np.random.default_rng(0)
            boxes[:, :3] += rng.normal(0.0, box_jitter, size=(len(boxes), 3))
        crops = person_crops(scene, boxes, enlarge=enlarge)
    if person_points is not None and len(person_points) != P:
        raise ValueError(f"person_points: {len(person_points)} clouds for {P} persons")
    if joints15 is not None and len(joints15) != P:
        raise ValueError(f"joints15: {len(joints15)} labels for {P} persons")
    samples, notes = [], []
    for p in range(P):
        note, center = "", None
        if person_points is not None:
            pts = np.asarray(person_points[p], dtype=np.float64).reshape(-1, 3)
            pts = pts[np.isfinite(pts).all(1)]
            center = cube_center(pts) if len(pts) else (crops[p].center if crops else None)
        elif crops is not None:
            pts, center = crops[p].points, crops[p].center
        else:
            pts = np.zeros((0, 3))
        if len(pts) == 0:
            note = "no LiDAR points: camera evidence only"
        if center is None and place is not None:
            center = place(p)
            if center is not None:
                note = "; ".join([n for n in (note, "cube centred on triangulated 2D detections") if n])
        if center is None:
            samples.append(None)
            notes.append("cannot place: no points, no box and no joint seen in two views")
            continue
        meta = {} if crops is None else {"box": crops[p].box}
        samples.append(PersonSample(points=pts, center=np.asarray(center, dtype=np.float64).reshape(3),
                                    cameras=list(cameras), det2d=det2d[p],
                                    joints15=None if joints15 is None else np.asarray(joints15[p]),
                                    person_id=ids[p], frame_index=int(frame_index), meta=meta))
        notes.append(note)
    return samples, notes
