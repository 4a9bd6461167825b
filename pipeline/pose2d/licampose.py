"""LiCamPose folders for the 2D estimator: each view's image, the persons to crop, and writing the
estimated 2D poses back in the folder layout (licampose_examples/FORMAT.md):

- BasketBall: images/camera/camera_{c}/{t:05d}.jpeg; poses pose_2d_ped/camera_{c}/{t:06d}_{ped:03d}.json
- BasketBallSync: images/{view}/camera_{t}.jpg; poses pred_2d_folder/{ped}/{view}/{t:05d}.json

Each pose file holds 15 [u, v, score] triples in full-resolution pixels, as the provided ones.
"""
from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.io.licampose import LiCamPoseFrame
from pipeline.pose2d.frame import FramePoses2D, ImageError, Target, estimate_frame, load_image
from sim.atomic import write_text_atomic
from sim.errors import UserError


class CalibrationError(UserError):
    """A view with images but no calibration."""


def _view_folder(fr: LiCamPoseFrame, v: int) -> str:
    """BasketBall's folder of view v: camera_<the calibration key of its camera>, which need not
    be the view's position v."""
    return f"camera_{fr.cameras[v].name.removeprefix('camera_') or v}"


def image_path(root, fr: LiCamPoseFrame, v: int) -> Path:
    """Where view v's image of the frame is named by the authors' convention: the name a missing
    image is reported under (the images read are the loader's, `fr.image_paths`, found by number)."""
    root = Path(root)
    if fr.layout == "basketball":
        return root / "images" / "camera" / _view_folder(fr, v) / f"{fr.index:05d}.jpeg"
    return root / "images" / str(fr.meta["views"][v]) / f"camera_{fr.index}.jpg"


def check_views(root, fr: LiCamPoseFrame) -> None:
    """Every image folder must have a camera: a view without calibration is an error naming it
    (its images would otherwise be silently ignored)."""
    root = Path(root)
    if fr.layout == "basketball":
        have = {int(c.name.split("_")[1]) for c in fr.cameras}
        for d in sorted((root / "images" / "camera").glob("camera_*")):
            m = re.fullmatch(r"camera_(\d+)", d.name)
            if d.is_dir() and m and int(m.group(1)) not in have:
                raise CalibrationError(f"{d}: no calibration for view {m.group(1)} in "
                                       f"{fr.meta.get('calibration', 'calibration.json')}")
    else:
        have = set(fr.meta["views"])
        for d in sorted((root / "images").iterdir()):
            if d.is_dir() and d.name.isdigit() and int(d.name) not in have:
                raise CalibrationError(f"{d}: no calibration for view {d.name} "
                                       f"({root / 'images' / f'camera_{d.name}.txt'} is missing)")


def frame_images(root, fr: LiCamPoseFrame) -> list:
    """Decoded images, one per camera. Documented fallback: a view whose image file is absent is
    None (estimate_frame skips it, its status says "no image") with a warning naming the file, so
    one camera that dropped a frame does not cost the others; ImageError when no view has an
    image, or naming a file that exists but cannot be decoded."""
    check_views(root, fr)
    expected = [image_path(root, fr, v) for v in range(len(fr.cameras))]
    found = (list(fr.image_paths) if len(fr.image_paths) == len(fr.cameras)
             else [p if p.is_file() else None for p in expected])
    absent = [e for f, e in zip(found, expected) if f is None]
    if expected and len(absent) == len(expected):
        raise ImageError(f"{root}: frame {fr.index} has no image in any view (e.g. {absent[0]})")
    for p in absent:
        warnings.warn(f"{p}: image not found; that view gets no estimated 2D poses", RuntimeWarning, stacklevel=2)
    return [None if f is None else load_image(f, cam) for f, cam in zip(found, fr.cameras)]


def targets_from_clouds(fr: LiCamPoseFrame) -> tuple[list[Target], np.ndarray]:
    """One target per person with a per-person cloud (points_ped)."""
    keep = [k for k, p in enumerate(fr.person_points) if len(p)]
    return [Target(points=fr.person_points[k]) for k in keep], fr.person_ids[keep]


def targets_from_detector(fr: LiCamPoseFrame, detector, match_m: float = 0.5):
    """Detect persons in the scene cloud; crop each box's points. A detection takes the id of the
    per-person cloud (when the folder has them) whose bird's-eye centre is nearest, within match_m,
    one to one; the others get new ids above the largest. Returns (targets, ids, boxes, scores)."""
    from scipy.optimize import linear_sum_assignment

    from pipeline.crops import person_crops

    det = detector(fr.points.astype(np.float32), None)
    boxes = np.asarray(det.boxes, dtype=np.float64).reshape(-1, 7)
    crops = person_crops(fr.points, boxes)
    ids = np.full(len(boxes), -1, dtype=np.int64)
    known = [(pid, (p.min(0) + p.max(0)) / 2) for pid, p in zip(fr.person_ids, fr.person_points) if len(p)]
    if known and len(boxes):
        d = np.linalg.norm(boxes[:, None, :2] - np.array([c for _, c in known])[None, :, :2], axis=-1)
        r, c = linear_sum_assignment(d)
        for i, j in zip(r, c):
            if d[i, j] <= match_m:
                ids[i] = known[j][0]
    nxt = int(max([int(i) for i in fr.person_ids] + [0])) + 1
    for i in np.flatnonzero(ids < 0):
        ids[i], nxt = nxt, nxt + 1
    targets = [Target(points=c.points, box=c.box) for c in crops]
    return targets, ids, boxes, np.asarray(det.scores, dtype=np.float64)


@dataclass
class FolderPoses2D:
    person_ids: np.ndarray          # (P,) ids of the estimated persons
    result: FramePoses2D            # det2d (P, V, 15, 3), status, notes, corrections
    persons_from: str               # "clouds" | "detect"
    boxes: np.ndarray | None        # (P, 7) detector boxes ("detect")

    def det2d_for(self, person_ids) -> tuple[np.ndarray, list[str]]:
        """The estimated 2D poses laid out for `person_ids` (NaN + score 0 for a person not
        estimated) and a note per person ("" when it has a pose in some view)."""
        pos = {int(i): k for k, i in enumerate(self.person_ids)}
        V = self.result.det2d.shape[1]
        det = np.full((len(person_ids), V, 15, 3), np.nan)
        det[..., 2] = 0.0
        notes = []
        for k, pid in enumerate(person_ids):
            if int(pid) in pos:
                det[k] = self.result.det2d[pos[int(pid)]]
                notes.append(self.result.notes[pos[int(pid)]])
            else:
                notes.append("no per-person cloud to crop the images with: no estimated 2D pose")
        return det, notes


def detector_for(fr: LiCamPoseFrame, checkpoint=None):
    """The clustering baseline (or PointPillars with a checkpoint) over the cloud's own x/y range."""
    from pipeline.detect import DetectorConfig, make_detector

    if len(fr.points) == 0:
        raise UserError(f"frame {fr.index}: no point cloud to detect persons in")
    lo, hi = fr.points.min(0), fr.points.max(0)
    rng = dict(x_range=(float(lo[0]), float(hi[0]) + 1e-3), y_range=(float(lo[1]), float(hi[1]) + 1e-3))
    if checkpoint:
        return make_detector("pointpillars", checkpoint=checkpoint, **rng)
    return make_detector("cluster", DetectorConfig(**rng).validate())


def estimate_folder(root, fr: LiCamPoseFrame, estimator, persons: str | None = None,
                    detector_checkpoint=None, mask: bool = True, **kwargs) -> FolderPoses2D:
    """2D poses for one frame of a LiCamPose folder from its images.

    persons: "clouds" (the per-person clouds; default when the folder has them) or "detect" (the
    detector on the scene cloud). With a scene cloud, the detections no per-person cloud accounts
    for are masked out as neighbours in "clouds" mode too. kwargs go to `estimate_frame`."""
    root = Path(root)
    images = frame_images(root, fr)
    mode = persons or ("clouds" if any(len(p) for p in fr.person_points) else "detect")
    if mode not in ("clouds", "detect"):
        raise ValueError(f"persons: must be 'clouds' or 'detect', got {mode!r}")
    if len(fr.points) == 0 and mode == "detect":
        raise UserError(f"{root}: frame {fr.index} has no point cloud to detect persons in")
    boxes, neighbours = None, []
    has_scene = bool(fr.meta.get("scene_cloud")) and len(fr.points) > 0   # an empty scene: nothing to mask with
    if mode == "clouds":
        targets, ids = targets_from_clouds(fr)
    if mode == "detect" or (has_scene and mask):
        det_targets, det_ids, det_boxes, _ = targets_from_detector(fr, detector_for(fr, detector_checkpoint))
        if mode == "detect":
            targets, ids, boxes = det_targets, det_ids, det_boxes
        else:
            known = {int(i) for i in ids}
            neighbours = [t.points for t, i in zip(det_targets, det_ids) if int(i) not in known]
    res = estimate_frame(estimator, images, fr.cameras, targets, mask=mask, neighbours=neighbours, **kwargs)
    return FolderPoses2D(person_ids=np.asarray(ids, dtype=np.int64), result=res, persons_from=mode, boxes=boxes)


def pose_path(out, fr: LiCamPoseFrame, person_id: int, v: int) -> Path:
    """Where view v's 2D pose of a person goes in the frame's layout (BasketBall: _view_folder;
    BasketBallSync: the view number)."""
    out = Path(out)
    if fr.layout == "basketball":
        return out / "pose_2d_ped" / _view_folder(fr, v) / f"{fr.index:06d}_{int(person_id):03d}.json"
    return out / "pred_2d_folder" / str(int(person_id)) / str(fr.meta["views"][v]) / f"{fr.index:05d}.json"


def write_poses(out, fr: LiCamPoseFrame, det2d: np.ndarray, person_ids) -> list[Path]:
    """One JSON file per (person, view) with a pose; views without one get no file (the importer
    reads a missing file as a missing detection). Dropped joints are written as [0, 0, 0]."""
    written = []
    for p, pid in enumerate(person_ids):
        for v in range(det2d.shape[1]):
            kp = det2d[p, v]
            if not (np.nan_to_num(kp[:, 2]) > 0).any():
                continue
            rows = [[round(float(u), 3), round(float(vv), 3), round(float(s), 4)] if s > 0 and np.isfinite(u)
                    else [0.0, 0.0, 0.0] for u, vv, s in kp]
            path = pose_path(out, fr, pid, v)
            write_text_atomic(path, json.dumps(rows) + "\n")
            written.append(path)
    return written
