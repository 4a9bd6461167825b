"""The label-free data path of adaptation: per-person samples of an unlabelled target dataset.

Every frame is read with `labels=False` (sim.dataset: no joints, boxes, point ids, persons or
grouping of 2D detections by true person are read; those files may even be absent). Person cubes
come from a detector's boxes on the frame's points; each box is linked to each view's unordered
2D detections by pipeline.adapt.association. The samples carry no 3D label (`joints15` None) and
are keyed by (frame, detection index), not by any true person id.

Counts of what was skipped are returned so metrics say how many persons adaptation saw: boxes
linked to no 2D detection in any view (`no_detections`; a LiDAR-only model could still use
them, the 2D loss could not) and boxes holding fewer than `min_points` points (`few_points`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pipeline.adapt.association import AssociationConfig, associate
from pipeline.pose.samples import seeded_subset
from sim.errors import UserError
from sim.persons import PersonSample, build_person_samples, person_crops


@dataclass
class TargetDataConfig:
    crop_enlarge: float = 0.2         # m, box enlargement when cropping points (as pose.crop_enlarge)
    min_points: int = 1               # boxes with fewer LiDAR points are skipped (counted)
    min_views: int = 1                # boxes linked to 2D detections in fewer views are skipped (counted)
    max_persons: int = 400            # seeded subset (CPU budget)
    association: AssociationConfig = field(default_factory=AssociationConfig)

    def __post_init__(self):
        if isinstance(self.association, dict):
            self.association = AssociationConfig(**self.association)
        self.validate()

    def validate(self):
        if self.crop_enlarge < 0:
            raise ValueError(f"crop_enlarge: must be >= 0, got {self.crop_enlarge}")
        for k in ("min_points", "max_persons"):
            if getattr(self, k) < 1:
                raise ValueError(f"{k}: must be >= 1, got {getattr(self, k)}")
        if self.min_views < 0:
            raise ValueError(f"min_views: must be >= 0, got {self.min_views}")
        self.association.validate()


def frame_samples(frame, boxes, cfg: TargetDataConfig, counts: dict | None = None) -> list[PersonSample]:
    """Label-free samples of one frame (attributes points, cameras, detections, index) for the
    boxes (P, 7) of a detector."""
    if frame.detections is None:
        raise UserError(f"frame {frame.index}: the dataset holds no per-view 2D detection lists "
                        "(detections.parquet; regenerate it with this simulator version or import them)")
    counts = counts if counts is not None else {}
    boxes = np.asarray(boxes, np.float64).reshape(-1, 7)
    points = np.asarray(frame.points, np.float64).reshape(-1, 3)
    crops = person_crops(points, boxes, enlarge=cfg.crop_enlarge)
    det2d, link = associate(boxes, [c.points for c in crops], list(frame.cameras), frame.detections,
                            cfg.association)
    counts["boxes"] = counts.get("boxes", 0) + len(crops)
    # the one builder, fed the crops the association used (each box's points: cube centre as
    # person_crops places it); person ids are the box indices, no labels
    samples, _ = build_person_samples(list(frame.cameras), det2d, person_points=[c.points for c in crops],
                                      frame_index=int(frame.index))
    out = []
    for k, (crop, sample) in enumerate(zip(crops, samples)):
        if len(crop.points) < cfg.min_points:      # (min_points >= 1: every kept box has points)
            counts["few_points"] = counts.get("few_points", 0) + 1
            continue
        if int((link[k] >= 0).sum()) < max(cfg.min_views, 1):
            counts["no_detections"] = counts.get("no_detections", 0) + 1
            continue
        sample.meta = {"box": crop.box, "views": int((link[k] >= 0).sum())}
        out.append(sample)
    return out


def target_samples(ds, boxes_fn: Callable, cfg: TargetDataConfig | None = None, seed: int = 0
                   ) -> tuple[list[PersonSample], dict]:
    """Label-free samples of every frame of `ds` (a sim.dataset.SimDataset, read with
    labels=False), boxes from `boxes_fn(frame) -> (P, 7)` (e.g. a detector on frame.points), then a
    seeded subset of at most cfg.max_persons (in frame order). Returns (samples, counts)."""
    cfg = cfg or TargetDataConfig()
    counts: dict = {"frames": len(ds)}
    samples, num_points, num_views = [], 0, 0
    for i in range(len(ds)):
        frame = ds.frame(i, labels=False)
        num_points += len(frame.points)
        num_views = max(num_views, len(frame.cameras))
        samples += frame_samples(frame, boxes_fn(frame), cfg, counts)
    counts["samples"] = len(samples)
    if not samples:
        # the boxes come from the LiDAR: a rig without one (camera-only nodes) has nothing to detect
        why = ("; it holds no LiDAR point: the person boxes come from the LiDAR" if not num_points else
               "; its rig has no camera: the persons are found by their 2D detections" if not num_views else "")
        raise UserError(f"{getattr(ds, 'root', 'target')}: no person box was linked to a 2D detection "
                        f"(counts {counts}){why}")
    samples = target_subset(samples, cfg.max_persons, seed)
    counts["used"] = len(samples)
    return samples, counts


def target_subset(samples: list, max_persons: int, seed: int) -> list:
    """At most max_persons of the adaptation persons `samples` (seeded, kept in order): the draw
    that the adapt stage and pipeline.captures share."""
    return seeded_subset(samples, max_persons, seed, "adapt_target")


def detector_boxes(detector) -> Callable:
    """boxes_fn for target_samples from a detector with the pipeline.detect call signature. The
    frames of one call are one sequence in time order, so the detector runs behind its static-
    background model (pipeline.detect.background, the detector's `cfg.background`; a fresh one
    per call)."""
    from pipeline.detect.background import sequence_detector

    detector = sequence_detector(detector)

    def boxes(frame):
        intensity = frame.point_intensity      # None: a capture whose clouds hold no intensities
        det = detector(np.asarray(frame.points, np.float32),
                       None if intensity is None else np.asarray(intensity, np.float32))
        return det.boxes
    return boxes
