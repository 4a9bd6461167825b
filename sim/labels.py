"""Labels derived from one scene frame: 2D projections with visibility, 3D boxes, per-point person and
body-part ids, and simulated 2D detections (the default stand-in for a 2D pose estimator).

Occlusion is decided by ray tests against the whole scene: a joint is occluded in a view when the
first surface hit on the segment camera -> joint belongs to another mesh (another person or a prop)
and lies more than `occlusion_tolerance_m` in front of the joint. Self-occlusion (an arm behind the
own torso) is not counted as occlusion, as in the usual multi-person pose datasets.
"""
from __future__ import annotations

import numpy as np

from sim.geometry import Camera, from_box_frame, to_box_frame
from sim.skeleton import FLIP15, J15


def project_joints(joints: np.ndarray, cameras: list[Camera]):
    """(P, 15, 3) -> joints2d (P, V, 15, 2), in_image (P, V, 15), depth (P, V, 15)."""
    P = joints.shape[0]
    V = len(cameras)
    uv = np.full((P, V, joints.shape[1], 2), np.nan)
    depth = np.zeros((P, V, joints.shape[1]))
    inside = np.zeros((P, V, joints.shape[1]), dtype=bool)
    for v, cam in enumerate(cameras):
        uv[:, v], depth[:, v] = cam.project(joints)
        inside[:, v] = cam.in_image(uv[:, v]) & (depth[:, v] > 0)
    return uv, inside, depth


def occlusion_mask(caster, cameras: list[Camera], joints: np.ndarray, person_mesh_ids: np.ndarray,
                   tolerance: float) -> np.ndarray:
    """(P, V, 15) True where the joint is hidden behind another mesh in that view (the own body's
    surface is stepped over: a joint lies inside its own body)."""
    from sim.raycast import segment_occluded

    P, J = joints.shape[:2]
    V = len(cameras)
    if P == 0 or V == 0:  # nobody, or a rig without cameras (LiDAR-only nodes): nothing to hide
        return np.zeros((P, V, J), dtype=bool)
    origins = np.repeat(np.stack([c.center for c in cameras]), P * J, axis=0)   # (V*P*J, 3)
    targets = np.tile(joints.reshape(-1, 3), (V, 1))
    owner = np.tile(np.repeat(person_mesh_ids, J), V)
    occluded = segment_occluded(caster, origins, targets, own_mesh_id=owner, tolerance=tolerance)
    return occluded.reshape(V, P, J).transpose(1, 0, 2)


def heading_yaw(joints15: np.ndarray) -> np.ndarray:
    """Facing direction (yaw about z) per person: forward = (l_hip - r_hip) x z, with the shoulders
    averaged in for robustness."""
    across = (joints15[:, J15["l_hip"]] - joints15[:, J15["r_hip"]]
              + joints15[:, J15["l_shoulder"]] - joints15[:, J15["r_shoulder"]])
    fwd = np.cross(across, np.array([0.0, 0.0, 1.0]))
    return np.arctan2(fwd[:, 1], fwd[:, 0])


def fit_boxes(vertices: np.ndarray, yaw: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Tight yawed boxes (P, 7) [cx, cy, cz, l, w, h, yaw] around each person's vertices (P, V, 3);
    l is along the facing direction."""
    boxes = np.zeros((len(vertices), 7))
    for p, (verts, a) in enumerate(zip(vertices, yaw)):
        local = to_box_frame(verts[:, :2], a)
        lo = np.array([local[:, 0].min(), local[:, 1].min(), verts[:, 2].min()]) - margin
        hi = np.array([local[:, 0].max(), local[:, 1].max(), verts[:, 2].max()]) + margin
        mid = (lo + hi) / 2
        boxes[p, :2], boxes[p, 2] = from_box_frame(mid[:2], a), mid[2]
        boxes[p, 3:6] = hi - lo
        boxes[p, 6] = a
    return boxes


def simulate_detections(joints2d: np.ndarray, in_image: np.ndarray, visible: np.ndarray,
                        depth: np.ndarray, cameras: list[Camera], cfg, rng: np.random.Generator) -> np.ndarray:
    """Noisy 2D detections (P, V, 15, 3) [u, v, score] from the true projections.

    The pixel noise scales with the person's image size (focal length / depth), occluded joints are
    noisier, less confident and often missed, a person-view is sometimes left/right swapped, and a
    few joints are gross outliers, mimicking top-down 2D estimators such as ViTPose or HRNet.
    Missed joints are NaN with score 0.
    """
    P, V, J = in_image.shape
    det = np.full((P, V, J, 3), np.nan, dtype=np.float32)
    det[..., 2] = 0.0
    if P == 0:
        return det
    fx = np.array([c.K[0, 0] for c in cameras])[None, :, None]
    scale = fx / 1000.0 * 10.0 / np.maximum(depth, 0.5)           # pixels per "1000 px at 10 m"
    sigma = cfg.det2d_sigma_px * scale * np.where(visible, 1.0, 3.0)
    noise = rng.normal(size=(P, V, J, 2)) * sigma[..., None]
    outlier = rng.random((P, V, J)) < cfg.det2d_outlier_prob
    noise[outlier] += rng.uniform(-1, 1, size=(int(outlier.sum()), 2)) * 40 * scale[outlier][:, None]
    score = np.where(visible, rng.normal(0.85, 0.07, (P, V, J)), rng.normal(0.45, 0.15, (P, V, J)))
    score = np.clip(score, 0.05, 0.99)
    missed = (~in_image) | (rng.random((P, V, J)) < cfg.det2d_miss_prob)
    missed |= (~visible) & (rng.random((P, V, J)) < cfg.det2d_miss_occluded_prob)
    # a person-view is detected only if enough of the person is in the image
    person_seen = in_image.sum(axis=2) >= 4
    missed |= ~person_seen[..., None]
    det[..., :2] = joints2d + noise
    det[..., 2] = score
    swap = (rng.random((P, V)) < cfg.det2d_swap_prob) & person_seen
    if swap.any():
        det[swap] = det[swap][:, list(FLIP15)]
        missed[swap] = missed[swap][:, list(FLIP15)]
    det[missed] = [np.nan, np.nan, 0.0]
    return det


def keypoints_seen(dets) -> np.ndarray:
    """(..., K) mask of the detected keypoints of 2D detections (..., K, 3) [u, v, score]: finite,
    with a positive score. A missed joint is NaN with score 0, as simulate_detections writes it and
    as the LiCamPose importer and the 2D pose estimator give it: the one test of "detected" that the
    association, the adaptation, the captures path and the 2D comparison share."""
    dets = np.asarray(dets, np.float64)
    return np.isfinite(dets).all(-1) & (np.nan_to_num(dets[..., 2]) > 0)


def point_labels(mesh_id: np.ndarray, prim_id: np.ndarray, person_ids: np.ndarray,
                 face_part: np.ndarray, num_people: int):
    """Per-point person track id (-1 background) and body part (-1 background) from ray hits,
    given that meshes 0..P-1 are the people (in order) and later meshes are props."""
    is_person = (mesh_id >= 0) & (mesh_id < num_people)
    person = np.full(mesh_id.shape, -1, dtype=np.int32)
    part = np.full(mesh_id.shape, -1, dtype=np.int16)
    person[is_person] = person_ids[mesh_id[is_person]]
    part[is_person] = face_part[prim_id[is_person]]
    return person, part


# A stick figure (15 joints, JOINTS15 order) in units of its height, origin at the feet, v down:
# the shape of a simulated false-positive detection (a person-like blob where nobody stands).
_FALSE_POSITIVE_FIGURE = np.array([
    [0.0, -0.82], [0.02, -0.93], [0.0, -0.52], [0.11, -0.8], [0.15, -0.64], [0.16, -0.5],
    [0.06, -0.52], [0.07, -0.28], [0.07, -0.02], [-0.11, -0.8], [-0.15, -0.64], [-0.16, -0.5],
    [-0.06, -0.52], [-0.07, -0.28], [-0.07, -0.02]])


def detection_lists(det2d: np.ndarray, cameras: list[Camera], cfg, rng: np.random.Generator,
                    min_keypoints: int = 4) -> list[np.ndarray]:
    """Every view's 2D detections as an unordered list, as a 2D pose estimator returns them:
    (D_v, 15, 3) [u, v, score] per view, in random order, holding the person-views of `det2d`
    (P, V, 15, 3) with at least `min_keypoints` detected joints (their misses and left/right
    swaps included) plus Poisson(`cfg.det2d_false_positive_rate`) false positives per view
    (stick figures of random size and place, low scores, some joints missed). The order carries
    no identity: linking a list entry to a person is the reader's task (pipeline.adapt.association)."""
    P, V = det2d.shape[:2]
    out = []
    for v, cam in enumerate(cameras):
        seen = [det2d[p, v] for p in range(P) if (det2d[p, v, :, 2] > 0).sum() >= min_keypoints]
        for _ in range(int(rng.poisson(cfg.det2d_false_positive_rate))):
            h = rng.uniform(0.1, 0.4) * cam.height
            foot = rng.uniform([0, 0.3 * cam.height], [cam.width, cam.height])
            fp = np.zeros((15, 3), np.float32)
            fp[:, :2] = foot + h * _FALSE_POSITIVE_FIGURE + rng.normal(0, 0.02 * h, (15, 2))
            fp[:, 2] = rng.uniform(0.1, 0.6, 15)
            fp[(rng.random(15) < 0.2) | ~cam.in_image(fp[:, :2])] = [np.nan, np.nan, 0.0]
            seen.append(fp)
        order = rng.permutation(len(seen))
        out.append(np.stack([seen[k] for k in order]).astype(np.float32) if seen
                   else np.zeros((0, 15, 3), np.float32))
    return out
