"""Synthetic person-like LiDAR frames: a TEST AND BENCHMARK FIXTURE, not the simulator.

Until the simulator's shards exist (sim.dataset.SimDataset), the detector's tests and benchmark
need frames with known boxes. People are upright compound shapes (two legs, an elliptic torso, a
head), sampled like a LiDAR would: only surfaces facing a sensor, with a density falling with the
squared distance; people do not occlude each other (a simplification). The floor, a few benches
and poles (non-person clutter) and scattered noise points fill the rest of the cloud."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import rotation_z
from sim.rng import rng_for


@dataclass
class SyntheticFrame:
    points: np.ndarray            # (N, 3) float32 world
    point_intensity: np.ndarray   # (N,) float32
    boxes: np.ndarray             # (P, 7) float64 gt boxes (cx, cy, cz, l, w, h, yaw)
    person_ids: np.ndarray        # (P,) int64
    point_person: np.ndarray      # (N,) int32, -1 for background


def _cylinder(rng, n, cx, cy, ra, rb, z0, z1):
    theta = rng.uniform(0, 2 * np.pi, n)
    pts = np.c_[cx + ra * np.cos(theta), cy + rb * np.sin(theta), rng.uniform(z0, z1, n)]
    normals = np.c_[np.cos(theta) / ra, np.sin(theta) / rb, np.zeros(n)]
    return pts, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _sphere(rng, n, centre, radius):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return centre + radius * d, d


def person_surface(rng, height: float, n: int = 3000):
    """Surface samples (n, 3) and normals of a standing person in its local frame (x = heading,
    feet at z = 0), and its tight box dims (l, w, h)."""
    leg_top, torso_top = 0.47 * height, 0.82 * height
    depth, shoulder = rng.uniform(0.10, 0.15), rng.uniform(0.18, 0.24)
    head_r = 0.095 * height / 1.75
    stride = rng.uniform(-0.25, 0.25)           # legs apart along the heading, as in walking
    parts = [
        _cylinder(rng, n // 5, stride / 2, 0.1, 0.07, 0.07, 0.0, leg_top),
        _cylinder(rng, n // 5, -stride / 2, -0.1, 0.07, 0.07, 0.0, leg_top),
        _cylinder(rng, 2 * n // 5, 0.0, 0.0, depth, shoulder, leg_top, torso_top),
        _sphere(rng, n // 5, np.array([0.0, 0.0, height - head_r]), head_r),
    ]
    pts = np.concatenate([p for p, _ in parts])
    normals = np.concatenate([q for _, q in parts])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre_local = (lo + hi) / 2
    return pts - np.r_[centre_local[:2], 0.0], normals, hi - lo


def synthetic_frame(seed: int, index: int = 0, *, num_people: int = 10,
                    court: tuple[float, float] = (28.0, 15.0), ground_z: float = 0.0,
                    num_points: int = 120_000, person_density: float = 1.0,
                    clutter: bool = True, centre=(0.0, 0.0)) -> SyntheticFrame:
    """One frame: `num_people` people inside a court of `court` metres centred at `centre`, four
    sensors at the court's sides, about `num_points` points in total."""
    rng = rng_for(seed, "detect_synthetic_frame", index)
    half = np.array(court) / 2
    cxy = np.asarray(centre, dtype=np.float64)
    sensors = np.array([[-half[0] - 1.5, 0, 3.0], [half[0] + 1.5, 0, 3.0],
                        [0, -half[1] - 1.5, 3.0], [0, half[1] + 1.5, 3.0]]) + np.r_[cxy, ground_z]
    # people: rejection sampling for non-overlapping footprints
    positions: list[np.ndarray] = []
    while len(positions) < num_people:
        p = cxy + rng.uniform(-half + 0.5, half - 0.5)
        if all(np.hypot(*(p - q)) > 0.9 for q in positions):
            positions.append(p)
    pts_all, inten_all, owner_all, boxes = [], [], [], []
    for k, pos in enumerate(positions):
        height = rng.uniform(1.55, 2.0)
        yaw = rng.uniform(-np.pi, np.pi)
        local, normals, dims = person_surface(rng, height)
        rot = rotation_z(yaw)
        world = local @ rot.T + np.r_[pos, ground_z]
        world_n = normals @ rot.T
        keep = np.zeros(len(world), dtype=bool)
        for sensor in sensors:
            to_sensor = sensor - world
            dist = np.linalg.norm(to_sensor, axis=1)
            facing = (world_n * to_sensor).sum(axis=1) > 0
            prob = np.clip(person_density * 60.0 / dist ** 2, 0, 1)
            keep |= facing & (rng.random(len(world)) < prob)
        world = world[keep] + rng.normal(0, 0.01, size=(keep.sum(), 3))
        pts_all.append(world)
        inten_all.append(rng.uniform(0.05, 0.35, len(world)))
        owner_all.append(np.full(len(world), k, dtype=np.int32))
        boxes.append([pos[0], pos[1], ground_z + height / 2, dims[0], dims[1], dims[2], yaw])
    n_person = sum(len(p) for p in pts_all)
    if clutter:
        for _ in range(4):          # benches: long, low, not person-sized
            centre_b = cxy + rng.uniform(-half, half)
            n = 800
            local = rng.uniform([-1.0, -0.25, 0.0], [1.0, 0.25, 0.5], size=(n, 3))
            local[: n // 2, 2] = 0.5
            ang = rng.uniform(0, np.pi)
            rot2 = rotation_z(ang)[:2, :2]
            pts = np.c_[local[:, :2] @ rot2.T + centre_b, local[:, 2] + ground_z]
            pts_all.append(pts), inten_all.append(rng.uniform(0.3, 0.9, n))
            owner_all.append(np.full(n, -1, dtype=np.int32))
        for _ in range(2):          # poles: thin, tall (3 m)
            centre_p = cxy + rng.uniform(-half, half)
            pts, _ = _cylinder(rng, 400, *centre_p, 0.05, 0.05, ground_z, ground_z + 3.0)
            pts_all.append(pts), inten_all.append(rng.uniform(0.5, 1.0, 400))
            owner_all.append(np.full(400, -1, dtype=np.int32))
        n_noise = 500
        noise = np.c_[cxy + rng.uniform(-half, half, size=(n_noise, 2)),
                      ground_z + rng.uniform(0.0, 3.0, n_noise)]
        pts_all.append(noise), inten_all.append(rng.uniform(0, 1, n_noise))
        owner_all.append(np.full(n_noise, -1, dtype=np.int32))
    n_ground = max(num_points - sum(len(p) for p in pts_all), 0)
    # floor density falls off away from the sensors: mix uniform with sensor-centred samples
    ground_xy = cxy + rng.uniform(-half - 1, half + 1, size=(n_ground, 2))
    near = rng.random(n_ground) < 0.5
    pick = sensors[rng.integers(0, 4, near.sum()), :2]
    ground_xy[near] = pick + rng.normal(0, 4.0, size=(near.sum(), 2))
    ground = np.c_[ground_xy, ground_z + rng.normal(0, 0.015, n_ground)]
    pts_all.append(ground), inten_all.append(rng.uniform(0.02, 0.2, n_ground))
    owner_all.append(np.full(n_ground, -1, dtype=np.int32))
    del n_person
    return SyntheticFrame(points=np.concatenate(pts_all).astype(np.float32),
                          point_intensity=np.concatenate(inten_all).astype(np.float32),
                          boxes=np.array(boxes, dtype=np.float64).reshape(-1, 7),
                          person_ids=np.arange(len(boxes), dtype=np.int64),
                          point_person=np.concatenate(owner_all))


class SyntheticDataset:
    """A frame list with the reader API the detector uses (len, frame(i, labels=True))."""

    def __init__(self, seed: int, num_frames: int, **frame_kwargs):
        self.seed, self.num_frames, self.frame_kwargs = seed, num_frames, frame_kwargs

    def __len__(self) -> int:
        return self.num_frames

    def frame(self, i: int, labels: bool = True) -> SyntheticFrame:
        if not 0 <= i < self.num_frames:
            raise IndexError(f"frame {i} out of range 0..{self.num_frames - 1}")
        return synthetic_frame(self.seed, i, **self.frame_kwargs)
