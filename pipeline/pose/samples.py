"""The per-person sample interface that training, evaluation and inference share, its encoding into
network inputs, adapters from dataset frames, and synthetic samples for tests and benchmarks.

A PersonSample (defined in sim.persons with the one builder of samples, so that the dataset reader
can yield them without importing pipeline/) is everything the pose stage sees of one person in one
frame: the points in or near the person's box, the cube centre, the calibrated cameras, the
per-view 2D detections and (when labelled) the 15 ground-truth joints.
"""
from __future__ import annotations

import numpy as np
import torch

from pipeline.pose.volume import CubeConfig, heatmap_volumes, occupancy_volumes
from sim.geometry import Camera, rotation_z, stack_cameras
from sim.persons import PersonSample, build_person_samples
from sim.rng import rng_for
from sim.skeleton import BONES15, J15


def encode_batch(samples, cube: CubeConfig, lidar: bool = True, camera: bool = True,
                 num_joints: int = 15, num_views: int | None = None, sample_ids=None) -> dict:
    """Network inputs for a batch of B samples, built at once in torch (pipeline.pose.volume), and
    what a custom loss needs. Keys:

    occupancy (B, C, G, G, G) float32 (C = cube.lidar_channels), heatmaps (B, K, G, G, G) float32 (zeros for an unused
    modality, so batches of every variant collate), center (B, 3) float32 cube centres, target
    (B, K, 3) float32 (NaN rows for missing labels / unlabelled samples), cameras
    (sim.geometry.CameraTensors, float64, full resolution, views padded to the longest rig),
    det2d (B, V, K, 3) float32 [u, v, score] full-resolution 2D detections (NaN / score 0 where
    missing and in padding views), sample_id (B,) int64 (`sample_ids`, default -1), person_id and
    frame_index (B,) int64, and world_rotation (B, 3, 3) / world_pivot (B, 3) float64: the
    training augmentation's change of world (X_batch = rotation (X - pivot) + pivot; identity for
    samples that were not rotated), so labels of the original world map into the batch's."""
    samples = list(samples)
    B, G, K = len(samples), int(cube.grid), int(num_joints)
    cams, det_t = batch_views(samples, num_joints=K, num_views=num_views)
    centers = torch.from_numpy(np.stack([np.asarray(s.center, np.float64).reshape(3) for s in samples]))
    if lidar:
        pts = [np.asarray(s.points, dtype=np.float64).reshape(-1, 3) for s in samples]
        bidx = torch.from_numpy(np.repeat(np.arange(B), [len(p) for p in pts]))
        occ = occupancy_volumes(torch.from_numpy(np.concatenate(pts)), bidx, centers, cube)
    else:
        occ = torch.zeros((B, cube.lidar_channels, G, G, G))
    hm = heatmap_volumes(cams, det_t, centers, cube) if camera else torch.zeros((B, K, G, G, G))
    target = np.stack([np.full((K, 3), np.nan) if s.joints15 is None
                       else np.asarray(s.joints15, dtype=np.float64).reshape(K, 3) for s in samples])
    ids = np.full(B, -1) if sample_ids is None else np.asarray(sample_ids).reshape(B)
    rot = np.stack([np.asarray(s.meta.get("world_rotation", np.eye(3)), np.float64) for s in samples])
    pivot = np.stack([np.asarray(s.meta.get("world_pivot", np.zeros(3)), np.float64) for s in samples])
    return {"occupancy": occ, "heatmaps": hm, "center": centers.to(torch.float32),
            "target": torch.from_numpy(target).to(torch.float32), "cameras": cams,
            "det2d": det_t.to(torch.float32), "sample_id": torch.as_tensor(ids, dtype=torch.int64),
            "person_id": torch.tensor([int(s.person_id) for s in samples], dtype=torch.int64),
            "frame_index": torch.tensor([int(s.frame_index) for s in samples], dtype=torch.int64),
            "world_rotation": torch.from_numpy(rot), "world_pivot": torch.from_numpy(pivot)}


def batch_views(samples, num_joints: int = 15, num_views: int | None = None):
    """The samples' cameras and 2D detections, views padded to the longest rig (or `num_views`):
    (sim.geometry.CameraTensors float64, det2d (B, V, K, 3) float64 tensor [u, v, score], NaN
    with score 0 in the padding views). A det2d of the wrong shape is refused naming the person."""
    samples = list(samples)
    K = int(num_joints)
    cams = stack_cameras([s.cameras for s in samples], num_views=num_views)
    det = np.full((len(samples), cams.num_views, K, 3), np.nan)
    det[..., 2] = 0.0
    for b, s in enumerate(samples):
        d = np.asarray(s.det2d, dtype=np.float64)
        if d.ndim != 3 or d.shape[0] != len(s.cameras) or d.shape[1:] != (K, 3):
            raise ValueError(f"det2d: expected ({len(s.cameras)}, {K}, 3), got {d.shape} "
                             f"(person {s.person_id}, frame {s.frame_index})")
        det[b, :len(s.cameras)] = d
    return cams, torch.from_numpy(det)


NETWORK_INPUTS = ("occupancy", "heatmaps", "center", "target")


def encode_sample(sample: PersonSample, cube: CubeConfig, lidar: bool = True, camera: bool = True,
                  num_joints: int = 15) -> dict[str, np.ndarray]:
    """Network inputs for one sample as NumPy arrays: occupancy (1,G,G,G), heatmaps (K,G,G,G),
    center (3,), target (K,3) (NaN rows for missing joints); `encode_batch` with B = 1."""
    enc = encode_batch([sample], cube, lidar=lidar, camera=camera, num_joints=num_joints)
    return {k: enc[k][0].numpy() for k in NETWORK_INPUTS}


# --- sample transforms --------------------------------------------------------------------------
def rotate_sample_z(sample: PersonSample, angle: float, pivot=None) -> PersonSample:
    """Rotate the world about the vertical axis through `pivot` (default: the cube centre).

    Points and joints rotate; every camera is re-posed so that it sees the rotated scene exactly
    as it saw the original one (sim.geometry.repose_for_world_rotation), so the 2D detections stay
    valid without change."""
    c = np.asarray(sample.center if pivot is None else pivot, dtype=np.float64)
    Rz = rotation_z(angle)

    def rot(X):
        return None if X is None else (np.asarray(X) - c) @ Rz.T + c

    cams = [cam.with_world_rotated(Rz, c) for cam in sample.cameras]
    return PersonSample(points=rot(sample.points), center=rot(sample.center), cameras=cams,
                        det2d=sample.det2d, joints15=rot(sample.joints15), person_id=sample.person_id,
                        frame_index=sample.frame_index, meta=dict(sample.meta))



# --- adapters from dataset frames -------------------------------------------------------------
def seeded_subset(samples: list, max_persons: int, seed: int, purpose: str) -> list:
    """At most `max_persons` of `samples` (the CPU budget), drawn by (seed, purpose), kept in their
    original order: the one subset draw of the pose and adaptation stages."""
    if len(samples) <= max_persons:
        return samples
    keep = np.sort(rng_for(seed, purpose + "_subset").choice(len(samples), max_persons, replace=False))
    return [samples[k] for k in keep]


def samples_from_frame(frame, boxes=None, enlarge: float = 0.2, box_jitter: float = 0.0,
                       rng: np.random.Generator | None = None, with_labels: bool = True,
                       persons=None) -> list[PersonSample]:
    """Per-person samples from a sim.dataset Frame (or any object with points, cameras, det2d,
    person_ids and, for ground-truth crops, boxes / joints15) through the one builder
    (sim.persons.build_person_samples). `boxes` overrides frame.boxes (e.g. detector output), one
    per person in frame order, or one per entry of `persons` (indices of the frame's persons,
    e.g. those a detection was matched to). `box_jitter` (m) perturbs box centres, so training
    sees crops as imperfect as a detector's."""
    boxes = np.array(frame.boxes if boxes is None else boxes, dtype=np.float64).reshape(-1, 7)
    persons = list(range(len(boxes))) if persons is None else [int(p) for p in persons]
    if len(persons) != len(boxes):
        raise ValueError(f"persons: {len(persons)} indices for {len(boxes)} boxes")
    joints = getattr(frame, "joints15", None) if with_labels else None
    # persons x views x joints, stated in full: a rig without cameras has 0 views (reshape(-1, 0, ...)
    # is ambiguous)
    det2d = np.asarray(frame.det2d, dtype=np.float64).reshape(len(frame.person_ids), len(frame.cameras), 15, 3)
    samples, _ = build_person_samples(
        list(frame.cameras), det2d[persons], points=frame.points, boxes=boxes,
        joints15=None if joints is None else np.asarray(joints)[persons],
        person_ids=np.asarray(frame.person_ids)[persons], frame_index=int(frame.index),
        enlarge=enlarge, box_jitter=box_jitter, rng=rng)
    return samples


# --- synthetic samples (tests, benchmarks) ----------------------------------------------------
def synthetic_skeleton(rng: np.random.Generator, root_xy=(0.0, 0.0)) -> np.ndarray:
    """A random, plausible standing/moving 15-joint pose (metres, z up), feet near z = 0."""
    yaw = rng.uniform(-np.pi, np.pi)
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    scale = rng.uniform(0.85, 1.1)
    j = np.zeros((15, 3))
    j[J15["mid_hip"]] = [root_xy[0], root_xy[1], 0.95 * scale]
    lean = rng.normal(0, 0.08) * fwd
    # neck on the shoulder line, the project's one neck (sim.skeleton.neck_from_shoulders)
    j[J15["neck"]] = j[J15["mid_hip"]] + 0.49 * scale * up + lean
    j[J15["nose"]] = j[J15["neck"]] + 0.23 * scale * up + 0.08 * fwd

    def limb(parent, child, length, mean_dir):
        d = mean_dir + rng.normal(0, 0.45, 3)
        d /= np.linalg.norm(d)
        j[child] = j[parent] + length * scale * d

    for side, s in (("l", 1.0), ("r", -1.0)):
        j[J15[f"{side}_shoulder"]] = j[J15["neck"]] + 0.18 * scale * s * left
        j[J15[f"{side}_hip"]] = j[J15["mid_hip"]] + 0.1 * scale * s * left
        limb(J15[f"{side}_shoulder"], J15[f"{side}_elbow"], 0.28, -up + 0.3 * s * left)
        limb(J15[f"{side}_elbow"], J15[f"{side}_wrist"], 0.25, -up + 0.5 * fwd)
        limb(J15[f"{side}_hip"], J15[f"{side}_knee"], 0.43, -up * 3 + 0.3 * fwd)
        limb(J15[f"{side}_knee"], J15[f"{side}_ankle"], 0.42, -up * 3 - 0.3 * fwd)
    j[:, 2] -= min(0.0, j[:, 2].min() - 0.05)  # keep the feet above the ground
    return j


def synthetic_points(joints: np.ndarray, rng: np.random.Generator, n: int = 300,
                     radius: float = 0.07) -> np.ndarray:
    """Points on the surface of capsules around the bones, one-sided like a LiDAR sees them."""
    bones = np.array(BONES15)
    lens = np.linalg.norm(joints[bones[:, 1]] - joints[bones[:, 0]], axis=1)
    b = rng.choice(len(bones), size=n, p=lens / lens.sum())
    t = rng.uniform(0, 1, n)[:, None]
    base = joints[bones[b, 0]] * (1 - t) + joints[bones[b, 1]] * t
    d = rng.normal(0, 1, (n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return base + radius * d


def synthetic_cameras(target, n_views: int = 4, radius: float = 8.0, width: int = 640,
                      height: int = 480, fx: float = 500.0, rng=None) -> list[Camera]:
    """`n_views` cameras on a circle around `target`, 2 m high, looking at it."""
    rng = rng or np.random.default_rng(0)
    cams = []
    phase = rng.uniform(0, 2 * np.pi)
    target = np.asarray(target, dtype=np.float64)
    for v in range(n_views):
        a = phase + 2 * np.pi * v / n_views + rng.normal(0, 0.1)
        eye = target + np.array([radius * np.cos(a), radius * np.sin(a), 0.0])
        eye[2] = 2.0
        cams.append(Camera.look_at(eye, [target[0], target[1], 1.0], width, height, fx, name=f"cam{v}"))
    return cams


def detections_from_joints(joints: np.ndarray, cameras: list[Camera], rng: np.random.Generator,
                           noise_px: float = 2.0, score: float = 0.9) -> np.ndarray:
    """det2d (V, J, 3): projections + Gaussian pixel noise, score `score`; out-of-image or behind
    the camera -> NaN with score 0 (as the simulator marks missed detections)."""
    out = []
    for cam in cameras:
        uv, _ = cam.project(joints)
        uv = uv + rng.normal(0, noise_px, uv.shape)
        ok = cam.in_image(uv)
        s = np.where(ok, score, 0.0)
        uv = np.where(ok[:, None], uv, np.nan)
        out.append(np.concatenate([uv, s[:, None]], axis=1))
    return np.stack(out)


def synthetic_sample(seed: int, index: int = 0, n_views: int = 4, n_points: int = 300,
                     noise_px: float = 2.0, **camera_kw) -> PersonSample:
    """One reproducible synthetic person: skeleton, points around its bones, cameras, detections."""
    rng = rng_for(seed, "pose_synthetic", index)
    joints = synthetic_skeleton(rng, root_xy=rng.uniform(-3, 3, 2))
    pts = synthetic_points(joints, rng, n=n_points)
    cams = synthetic_cameras(joints[J15["mid_hip"]], n_views=n_views, rng=rng, **camera_kw)
    det = detections_from_joints(joints, cams, rng, noise_px=noise_px)
    center = (pts.min(0) + pts.max(0)) / 2
    return PersonSample(points=pts, center=center, cameras=cams, det2d=det, joints15=joints,
                        person_id=index, frame_index=index)


def synthetic_rig_samples(cameras: list[Camera], n: int, seed: int, xy_min, xy_max,
                          floor_z: float = 0.0, n_points: int = 300, noise_px: float = 3.0) -> list[PersonSample]:
    """`n` synthetic persons standing on the plane z = floor_z inside [xy_min, xy_max], seen by a
    given (e.g. real, imported) camera rig: a quick stand-in training set for that rig when no
    simulated dataset exists. Persons seen in fewer than two views are skipped and redrawn."""
    out, k = [], 0
    lo, hi = np.asarray(xy_min, dtype=np.float64), np.asarray(xy_max, dtype=np.float64)
    while len(out) < n:
        rng = rng_for(seed, "pose_synthetic_rig", k)
        k += 1
        joints = synthetic_skeleton(rng, root_xy=rng.uniform(lo, hi))
        joints[:, 2] += floor_z
        det = detections_from_joints(joints, cameras, rng, noise_px=noise_px)
        if ((det[..., 2] > 0).sum(1) >= 8).sum() < 2:
            continue
        pts = synthetic_points(joints, rng, n=n_points)
        out.append(PersonSample(points=pts, center=(pts.min(0) + pts.max(0)) / 2, cameras=list(cameras),
                                det2d=det, joints15=joints, person_id=k, frame_index=k))
    return out
