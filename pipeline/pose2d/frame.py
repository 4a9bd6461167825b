"""Top-down 2D poses for every person and view of one frame.

    res = estimate_frame(estimator, images, cameras, persons)
    res.det2d      # (P, V, 15, 3) full-resolution [u, v, score]; NaN + score 0 where dropped
    res.status     # (P, V) why each view was kept or dropped
    res.notes      # per person: "" or why it has no 2D pose at all

Each person is given by its LiDAR points (`Target.points`) and/or a 3D box (`Target.box`, from
the detector). Per view: the 3D box (the points' extent when no box is given) is projected, its
2D box makes the first crop, and the estimator refines it (pipeline.pose2d.estimator). Persons
overlapping in a view are separated by `PersonMask` (pixels nearer a neighbour's projected points
are painted over). A result is dropped for the view when the estimator's pose flag is below
`flag_threshold`, and when most of its joints leave the person's projected box (grown by
`box_slack` of its size), which is what a jump to a neighbour looks like; single joints outside
the box are dropped alone. Nothing is dropped silently: every (person, view) has a status. With
three or more views, a view whose left and right limbs disagree with the other views is
corrected (pipeline.pose2d.consistency), and the correction is recorded.

Images may be smaller than the cameras' resolution (simulated datasets store them at a scale,
e.g. 0.25): crops are made with `Camera.scaled(scale)` and keypoints are returned at the cameras'
full resolution, u_full = (u + 0.5) / scale - 0.5, like every 2D detection in the project.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.pose2d.crops import PersonMask, box_in_view, crop_from_box, extent_box, project_in_front
from sim.errors import UserError
from sim.geometry import Camera

NUM_JOINTS = 15


class ImageError(UserError):
    """A missing, unreadable or wrongly sized camera image."""


@dataclass
class Target:
    points: np.ndarray | None = None   # (n, 3) the person's LiDAR points
    box: np.ndarray | None = None      # (7,) cx, cy, cz, l, w, h, yaw


@dataclass
class FramePoses2D:
    det2d: np.ndarray                  # (P, V, 15, 3)
    flags: np.ndarray                  # (P, V) estimator pose flag (NaN where not run)
    status: list[list[str]]            # (P, V) "ok" | "not in view" | "flag 0.12 < 0.5" | ...
    notes: list[str] = field(default_factory=list)
    corrections: list[list[str]] = field(default_factory=list)   # per person: left/right exchanges
    seconds_per_person_view: float = float("nan")


def load_image(path, camera: Camera | None = None):
    """An RGB PIL image, decoded now; one-line ImageError naming the file when it cannot be used."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise ImageError(f"{path}: image not found")
    try:
        with Image.open(path) as im:
            img = im.convert("RGB")
            img.load()
    except (UnidentifiedImageError, OSError, ValueError) as e:
        raise ImageError(f"{path}: unreadable image ({type(e).__name__}: {e})") from None
    if camera is not None:
        check_image_size(img.size, camera, path)
    return img


def check_image_size(size, camera: Camera, name) -> float:
    """The image's scale relative to the camera; ImageError when the aspect ratio differs."""
    w, h = size
    sx, sy = w / camera.width, h / camera.height
    if abs(sx - sy) > 2.0 / min(camera.width, camera.height):
        raise ImageError(f"{name}: image is {w}x{h}, camera {camera.name or '?'} is "
                         f"{camera.width}x{camera.height} (not the same aspect ratio)")
    return sx


def _as_pil(image):
    from PIL import Image

    return image if isinstance(image, Image.Image) else Image.fromarray(np.asarray(image, dtype=np.uint8))


def estimate_frame(estimator, images, cameras: list[Camera], persons: list[Target],
                   flag_threshold: float = 0.5, box_slack: float = 0.15, mask_margin: float = 0.08,
                   mask: bool = True, neighbours=(), left_right: bool = True) -> FramePoses2D:
    """2D poses of every person in every view (see the module docstring).

    images: one per camera, PIL images or (H, W, 3) uint8 arrays (None: the view is skipped);
    mask_margin: fraction of the person's 2D box height kept around its own points;
    neighbours: point clouds of other people (e.g. unannotated detections), used for masking only;
    left_right: exchange a view's left/right limbs when the other views disagree with its labels
    (pipeline.pose2d.consistency; needs >= 3 views of the person)."""
    import time

    if len(images) != len(cameras):
        raise ValueError(f"images: {len(images)} images for {len(cameras)} cameras")
    P, V = len(persons), len(cameras)
    det = np.full((P, V, NUM_JOINTS, 3), np.nan)
    det[..., 2] = 0.0
    flags = np.full((P, V), np.nan)
    status = [["" for _ in range(V)] for _ in range(P)]
    boxes3d, clouds = [], []
    for t in persons:
        pts = np.zeros((0, 3)) if t.points is None else np.asarray(t.points, dtype=np.float64).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(1)]
        clouds.append(pts)
        boxes3d.append(np.asarray(t.box, dtype=np.float64) if t.box is not None
                       else (extent_box(pts) if len(pts) else None))
    runs, t0 = 0, time.perf_counter()
    for v, (img, cam) in enumerate(zip(images, cameras)):
        if img is None:
            for p in range(P):
                status[p][v] = "no image"
            continue
        img = _as_pil(img)
        scale = check_image_size(img.size, cam, cam.name or f"view {v}")
        vcam = cam if abs(scale - 1.0) < 1e-9 else cam.scaled(scale)
        uvs = [project_in_front(vcam, c) for c in clouds]
        extra = [project_in_front(vcam, c) for c in neighbours]
        for p in range(P):
            if boxes3d[p] is None:
                status[p][v] = "no points and no box"
                continue
            bx = box_in_view(vcam, boxes3d[p])
            if bx is None:
                status[p][v] = "not in view"
                continue
            lo, hi = bx
            keep_fn = None
            if mask:
                others = [uvs[q] for q in range(P) if q != p and len(uvs[q])] + [e for e in extra if len(e)]
                m = PersonMask(uvs[p], np.concatenate(others) if others else np.zeros((0, 2)),
                               margin=mask_margin * float(hi[1] - lo[1]))
                keep_fn = m.keep if m.active else None
            pose = estimator.estimate(img, crop_from_box(lo, hi), keep_fn)
            runs += 1
            flags[p, v] = pose.flag
            if not pose.flag >= flag_threshold:
                status[p][v] = f"flag {pose.flag:.2f} < {flag_threshold}"
                continue
            kp = pose.keypoints.copy()
            slack = box_slack * (hi - lo)
            inside = ((kp[:, :2] >= lo - slack) & (kp[:, :2] <= hi + slack)).all(1) & np.isfinite(kp[:, :2]).all(1)
            if inside.sum() < NUM_JOINTS / 2:
                status[p][v] = f"left its box ({NUM_JOINTS - int(inside.sum())} of {NUM_JOINTS} joints outside)"
                continue
            kp[~inside] = [np.nan, np.nan, 0.0]
            kp[:, :2] = (kp[:, :2] + 0.5) / scale - 0.5
            det[p, v] = kp
            outside = NUM_JOINTS - int(inside.sum())
            status[p][v] = "ok" if not outside else f"ok ({outside} joints outside its box dropped)"
    corrections: list[list[str]] = [[] for _ in range(P)]
    if left_right:
        from pipeline.pose2d.consistency import fix_left_right

        for p in range(P):
            det[p], corrections[p] = fix_left_right(cameras, det[p])
    notes = []
    for p in range(P):
        if any(s.startswith("ok") for s in status[p]):
            notes.append("")
        else:
            reasons = sorted(set(status[p]))
            notes.append("no 2D pose in any view (" + "; ".join(reasons) + ")")
    dt = (time.perf_counter() - t0) / runs if runs else float("nan")
    return FramePoses2D(det2d=det, flags=flags, status=status, notes=notes, corrections=corrections,
                        seconds_per_person_view=dt)
