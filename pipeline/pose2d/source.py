"""Where a 3D pose step gets its 2D poses: the ones provided with the data, or the estimator run
on the images (`python -m pipeline.pose.infer --pose2d auto|estimator|provided`).

auto: each person keeps its provided 2D poses when it has any; the persons without any (all of
them in a raw capture of images and clouds) get the estimator's, in frames that have images (in a
frame without any image they keep none, and their note says so). A person the estimator finds in
no view keeps its LiDAR evidence, and its PersonPose note says so (never silently dropped).
"""
from __future__ import annotations

import functools

import numpy as np

from pipeline.crops import person_crops
from pipeline.pose2d.frame import FramePoses2D, Target, estimate_frame
from sim.labels import keypoints_seen

CHOICES = ("auto", "estimator", "provided")
NO_2D_NOTE = "no 2D pose in any view from the estimator: LiDAR evidence only"
NO_IMAGE_NOTE = "no 2D pose provided and no image in this frame to estimate one from: LiDAR evidence only"


@functools.lru_cache(maxsize=1)
def default_estimator():
    """The pinned BlazePose estimator, loaded once per process: a sequence's frames share it."""
    from pipeline.pose2d.estimator import BlazePoseEstimator

    return BlazePoseEstimator()


def _has_2d(det2d) -> bool:
    return bool(keypoints_seen(det2d).any())


def wants_estimator(mode: str, provided_det2d) -> bool:
    """Whole-frame choice (simulated data: every person has simulated 2D detections)."""
    if mode not in CHOICES:
        raise ValueError(f"pose2d: must be one of {', '.join(CHOICES)}, got {mode!r}")
    return mode == "estimator" or (mode == "auto" and not _has_2d(provided_det2d))


def estimate_sim_frame(estimator, fr, boxes=None, enlarge: float = 0.2, **kwargs) -> FramePoses2D:
    """2D poses for every person of a `sim.dataset.Frame` from its images, cropped by `boxes`
    (default: the frame's ground-truth boxes). Images are at the dataset's render scale; the
    poses come back at the cameras' full resolution, like the frame's det2d. A dataset written
    without images raises DatasetError (one line)."""
    boxes = fr.boxes if boxes is None else boxes
    if boxes is None:
        raise ValueError("boxes: read the frame with labels=True or pass detector boxes")
    images = fr.images()
    crops = person_crops(fr.points, boxes, enlarge=enlarge)
    targets = [Target(points=c.points, box=c.box) for c in crops]
    return estimate_frame(estimator, images, fr.cameras, targets, **kwargs)


def _notes(notes: list[str]) -> list[str]:
    return [f"{NO_2D_NOTE} ({n})" if n else "" for n in notes]


def det2d_for_licampose(root, fr, mode: str = "auto", estimator=None) -> tuple[np.ndarray, list[str]]:
    """(det2d (P, V, 15, 3) for fr.person_ids, a 2D note per person)."""
    if mode not in CHOICES:
        raise ValueError(f"pose2d: must be one of {', '.join(CHOICES)}, got {mode!r}")
    given = [_has_2d(d) for d in fr.det2d]
    if mode == "provided" or (mode == "auto" and all(given)):
        return fr.det2d, [""] * len(fr.person_ids)
    if mode == "auto" and all(p is None for p in fr.image_paths):
        # nothing to estimate from in this frame (a capture's images cover some frames only): the
        # provided poses stand, and the persons without any are said to have none
        return fr.det2d, ["" if g else NO_IMAGE_NOTE for g in given]
    from pipeline.pose2d.licampose import estimate_folder

    fp = estimate_folder(root, fr, estimator or default_estimator(), persons="clouds")
    det, notes = fp.det2d_for(fr.person_ids)
    notes = _notes(notes)
    if mode == "auto":  # persons with provided 2D keep theirs
        for k, g in enumerate(given):
            if g:
                det[k], notes[k] = fr.det2d[k], ""
    return det, notes


def det2d_for_sim(fr, mode: str = "auto", estimator=None, boxes=None) -> tuple[np.ndarray, list[str]]:
    """(det2d (P, V, 15, 3) for fr.person_ids, a 2D note per person)."""
    if not wants_estimator(mode, fr.det2d):
        return fr.det2d, [""] * len(fr.person_ids)
    res = estimate_sim_frame(estimator or default_estimator(), fr, boxes=boxes)
    return res.det2d, _notes(res.notes)
