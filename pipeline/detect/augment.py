"""Training-time augmentation of one frame (points, intensity, gt boxes), all draws from a given
numpy Generator so that a (seed, epoch, frame) triple always gives the same augmented frame.

Order: person copy-paste (from a bank of training-set person crops) -> point dropout -> global
flip / rotation about z / scale about the range centre. Pasted people are placed on the frame's
ground plane at free spots and replace the frame's non-ground points inside their footprint; they
do not occlude anything behind them (a simplification, see docs/detection.md)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import from_box_frame, points_in_box, to_box_frame

from .config import DetectorConfig
from .ground import GroundPlane


@dataclass
class PersonSample:
    points: np.ndarray      # (n, 3) in the box frame: x along the heading, z = height above ground
    intensity: np.ndarray   # (n,)
    dims: np.ndarray        # (3,) l, w, h
    centre_height: float    # box centre height above the ground


def collect_person_bank(frames, grounds, max_people: int = 400, enlarge: float = 0.05):
    """Person crops from (points, intensity, boxes) frames, in their boxes' local frames."""
    bank: list[PersonSample] = []
    for (points, intensity, boxes), ground in zip(frames, grounds):
        for box in boxes:
            mask = points_in_box(points, box, enlarge)
            if mask.sum() < 5:
                continue
            local = np.c_[to_box_frame(points[mask][:, :2], box[6], np.asarray(box[:2])),
                          ground.height(points[mask])]
            bank.append(PersonSample(local.astype(np.float32), intensity[mask].astype(np.float32),
                                     np.asarray(box[3:6], dtype=np.float64),
                                     float(box[2] - ground.z_at(box[0], box[1]))))
            if len(bank) >= max_people:
                return bank
    return bank


def augment_frame(points, intensity, boxes, ground: GroundPlane, cfg: DetectorConfig,
                  rng: np.random.Generator, bank: list[PersonSample] | None = None):
    points = np.asarray(points, dtype=np.float32)
    intensity = np.asarray(intensity, dtype=np.float32)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7).copy()
    (x0, x1), (y0, y1) = cfg.x_range, cfg.y_range
    if bank and cfg.aug_copy_paste > 0:
        new_pts, new_int, new_boxes = [], [], []
        occupied = [b[:2] for b in boxes]
        for _ in range(int(rng.integers(0, cfg.aug_copy_paste + 1))):
            sample = bank[int(rng.integers(len(bank)))]
            for _attempt in range(10):
                xy = rng.uniform([x0 + 1, y0 + 1], [x1 - 1, y1 - 1])
                if all(np.hypot(*(xy - o)) > 1.0 for o in occupied):
                    break
            else:
                continue
            yaw = rng.uniform(-np.pi, np.pi)
            lp = sample.points
            gz = float(ground.z_at(*xy))
            world = np.c_[from_box_frame(lp[:, :2], yaw, xy), gz + lp[:, 2]]
            box = np.r_[xy, gz + sample.centre_height, sample.dims, yaw]
            # clear the spot: drop non-ground points of the frame inside the pasted footprint
            inside = points_in_box(points, box, 0.05) & (ground.height(points) > 0.1)
            points, intensity = points[~inside], intensity[~inside]
            occupied.append(xy)
            new_pts.append(world), new_int.append(sample.intensity), new_boxes.append(box)
        if new_pts:
            points = np.concatenate([points, *new_pts]).astype(np.float32)
            intensity = np.concatenate([intensity, *new_int]).astype(np.float32)
            boxes = np.concatenate([boxes, np.array(new_boxes)])
    if cfg.aug_point_dropout > 0 and len(points):
        keep = rng.random(len(points)) >= rng.uniform(0, cfg.aug_point_dropout)
        points, intensity = points[keep], intensity[keep]
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    xy = points[:, :2].astype(np.float64) - centre
    bxy = boxes[:, :2] - centre
    yaw = boxes[:, 6].copy()
    if cfg.aug_flip and rng.random() < 0.5:        # mirror y -> -y
        xy[:, 1] *= -1
        bxy[:, 1] *= -1
        yaw = -yaw
    angle = rng.uniform(-cfg.aug_rotation, cfg.aug_rotation) if cfg.aug_rotation > 0 else 0.0
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    scale = rng.uniform(*cfg.aug_scale)
    xy = (xy @ rot.T) * scale + centre
    bxy = (bxy @ rot.T) * scale + centre
    # heights scale about the ground (the ground is re-estimated on the augmented cloud; for a
    # horizontal floor, scaling z about the ground keeps it where it was)
    z = ground.z_at(points[:, 0], points[:, 1])
    new_z = z + (points[:, 2] - z) * scale
    bz = ground.z_at(boxes[:, 0], boxes[:, 1])
    new_bz = bz + (boxes[:, 2] - bz) * scale
    out_points = np.c_[xy, new_z].astype(np.float32)
    out_boxes = np.c_[bxy, new_bz, boxes[:, 3:6] * scale, np.arctan2(np.sin(yaw + angle), np.cos(yaw + angle))]
    return out_points, intensity, out_boxes
