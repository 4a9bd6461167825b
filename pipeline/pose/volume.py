"""Per-person network inputs: the cube grid, LiDAR occupancy and back-projected 2D pose heatmaps.

The cube (edge `edge` m, `grid` nodes per axis, spacing edge/(grid-1)) is centred at the centre of
the person's point bounding box (pipeline.crops.cube_center). Node (i, j, k) sits at
centre - edge/2 + (i, j, k) * spacing: axis order x, y, z (world axes; the cube is not rotated).

Camera evidence. For every view a 2D heatmap per joint is a Gaussian (sigma in heatmap pixels,
peak = detection score) at the detected keypoint, at 1/4 image resolution (Camera.scaled). Every
node is projected into every view through sim.geometry (the project's one camera model) and the
heatmaps are sampled bilinearly (torch grid_sample). The volume for joint j is the mean over the
views in which (a) the node projects inside the image and (b) joint j was detected: finite u, v,
score > 0 and inside the image. So a view with no detection of the person, or a joint missing in
one view, is excluded from that joint's average instead of pulling it towards zero (a person seen
by 2 of 4 cameras keeps full-strength evidence). Nodes with no such view get 0.

Heatmaps are rendered only inside the window onto which the cube projects (plus a margin), which
gives exactly the values of the full-image heatmap at the sampled points at a fraction of the cost.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
import torch.nn.functional as F

from sim.geometry import Camera


@dataclass
class CubeConfig:
    edge: float = 2.0              # cube edge, metres (paper: 2 m)
    grid: int = 32                 # nodes per axis (paper: 64)
    heatmap_scale: float = 0.25    # heatmap resolution relative to the image (paper: 1/4)
    sigma: float = 2.0             # Gaussian sigma of 2D heatmaps, heatmap pixels

    def __post_init__(self):
        self.validate()

    def validate(self):
        if not self.edge > 0:
            raise ValueError(f"edge: must be > 0 m, got {self.edge}")
        if int(self.grid) < 2:
            raise ValueError(f"grid: must be >= 2 nodes per axis, got {self.grid}")
        if not 0 < self.heatmap_scale <= 1:
            raise ValueError(f"heatmap_scale: must be in (0, 1], got {self.heatmap_scale}")
        if not self.sigma > 0:
            raise ValueError(f"sigma: must be > 0 heatmap pixels, got {self.sigma}")

    @property
    def spacing(self) -> float:
        return self.edge / (self.grid - 1)


@lru_cache(maxsize=8)
def _offsets(edge: float, grid: int) -> np.ndarray:
    a = -edge / 2 + np.arange(grid) * (edge / (grid - 1))
    gx, gy, gz = np.meshgrid(a, a, a, indexing="ij")
    out = np.stack([gx, gy, gz], axis=-1)
    out.setflags(write=False)
    return out


def cube_offsets(cfg: CubeConfig) -> np.ndarray:
    """Node positions relative to the cube centre, (G, G, G, 3), indexed [x, y, z] (read-only)."""
    return _offsets(float(cfg.edge), int(cfg.grid))


def cube_nodes(center, cfg: CubeConfig) -> np.ndarray:
    """World positions of the cube's nodes, (G, G, G, 3)."""
    return cube_offsets(cfg) + np.asarray(center, dtype=np.float64).reshape(3)


def lidar_occupancy(points: np.ndarray, center, cfg: CubeConfig) -> np.ndarray:
    """Binary occupancy (G, G, G) float32: 1 at the node nearest to each point inside the cube.

    Points outside the cube and non-finite points are ignored; no points gives an empty volume
    (the network then relies on camera evidence)."""
    occ = np.zeros((cfg.grid,) * 3, dtype=np.float32)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(1)]
    if len(pts) == 0:
        return occ
    idx = np.rint((pts - np.asarray(center, dtype=np.float64) + cfg.edge / 2) / cfg.spacing).astype(np.int64)
    ok = ((idx >= 0) & (idx < cfg.grid)).all(1)
    idx = idx[ok]
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = 1.0
    return occ


def valid_keypoints(det2d: np.ndarray, cameras: list[Camera]) -> np.ndarray:
    """(V, J) bool: keypoint finite, score > 0 (and finite) and inside its image."""
    det2d = np.asarray(det2d, dtype=np.float64)
    ok = np.isfinite(det2d).all(-1) & (np.nan_to_num(det2d[..., 2]) > 0)
    for v, cam in enumerate(cameras):
        ok[v] &= cam.in_image(np.nan_to_num(det2d[v, :, :2], nan=-1e9))
    return ok


def _window(cam: Camera, center, cfg: CubeConfig, margin: int) -> tuple[int, int, int, int]:
    """Pixel window [u0, u1) x [v0, v1) of the scaled image that the cube projects onto."""
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * cfg.edge / 2
    uv, depth = cam.project(corners + np.asarray(center).reshape(3))
    if not np.isfinite(uv).all():  # cube straddles the camera plane: use the whole image
        return 0, cam.width, 0, cam.height
    u0 = int(np.clip(np.floor(uv[:, 0].min()) - margin, 0, cam.width))
    u1 = int(np.clip(np.ceil(uv[:, 0].max()) + margin + 1, 0, cam.width))
    v0 = int(np.clip(np.floor(uv[:, 1].min()) - margin, 0, cam.height))
    v1 = int(np.clip(np.ceil(uv[:, 1].max()) + margin + 1, 0, cam.height))
    return u0, u1, v0, v1


def render_heatmaps(keypoints: np.ndarray, scores: np.ndarray, window, sigma: float) -> np.ndarray:
    """Gaussian heatmaps (J, v1-v0, u1-u0) over a pixel window, peak = score per joint; joints with
    score 0 give all-zero maps. keypoints (J, 2) in the same (scaled) pixel frame as the window."""
    u0, u1, v0, v1 = window
    us = np.arange(u0, u1, dtype=np.float64)
    vs = np.arange(v0, v1, dtype=np.float64)
    kp = np.nan_to_num(keypoints, nan=-1e9)
    gu = np.exp(-((us[None, :] - kp[:, :1]) ** 2) / (2 * sigma ** 2))      # (J, W)
    gv = np.exp(-((vs[None, :] - kp[:, 1:2]) ** 2) / (2 * sigma ** 2))     # (J, H)
    return (np.asarray(scores)[:, None, None] * gv[:, :, None] * gu[:, None, :]).astype(np.float32)


def heatmap_volume(cameras: list[Camera], det2d: np.ndarray, center, cfg: CubeConfig) -> np.ndarray:
    """Back-projected heatmap volume (J, G, G, G) float32 for one person (see module docstring).

    cameras: full-resolution cameras; det2d (V, J, 3) full-resolution [u, v, score], NaN allowed."""
    det2d = np.asarray(det2d, dtype=np.float64)
    if det2d.ndim != 3 or det2d.shape[0] != len(cameras) or det2d.shape[2] != 3:
        raise ValueError(f"det2d: expected ({len(cameras)}, J, 3), got {det2d.shape}")
    J, G = det2d.shape[1], cfg.grid
    valid = valid_keypoints(det2d, cameras)
    # float32 nodes: half the projection cost, and far below the heatmaps' pixel precision
    nodes = cube_nodes(center, cfg).reshape(-1, 3).astype(np.float32)
    total = torch.zeros((J, nodes.shape[0]))
    # weight[v, j] * inside[v, n] says which (view, joint, node) enter the average; the sampled
    # values are already 0 wherever that weight is 0 (score-0 heatmaps, nodes sent off the grid),
    # so the sum needs no mask and the counts are one small product at the end (hot path)
    weights, insides = [], []
    margin = int(np.ceil(3 * cfg.sigma)) + 1
    for v, cam in enumerate(cameras):
        if not valid[v].any():
            continue  # no detection of this person in this view: excluded, not a zero
        cam_s = cam.scaled(cfg.heatmap_scale)
        uv, _ = cam_s.project(nodes)
        inside = cam_s.in_image(uv)
        if not inside.any():
            continue
        u0, u1, v0, v1 = _window(cam_s, center, cfg, margin)
        if u1 - u0 < 2 or v1 - v0 < 2:
            continue
        kp = (det2d[v, :, :2] + 0.5) * cfg.heatmap_scale - 0.5  # full-res -> heatmap pixels
        scores = np.where(valid[v], det2d[v, :, 2], 0.0)
        hm = torch.from_numpy(render_heatmaps(kp, scores, (u0, u1, v0, v1), cfg.sigma))
        # align_corners=True: -1 and +1 are the centres of the window's first and last pixels;
        # nodes outside the image (or behind the camera) are sent far outside the grid -> 0
        g = np.stack([2 * (uv[:, 0] - u0) / (u1 - u0 - 1) - 1,
                      2 * (uv[:, 1] - v0) / (v1 - v0 - 1) - 1], -1)
        g = np.where(inside[:, None], g, -10.0).astype(np.float32)
        total += F.grid_sample(hm[None], torch.from_numpy(g)[None, None], mode="bilinear",
                               padding_mode="zeros", align_corners=True)[0, :, 0]   # (J, N)
        weights.append(valid[v])
        insides.append(inside)
    if not weights:
        return np.zeros((J, G, G, G), dtype=np.float32)
    count = torch.from_numpy(np.stack(weights).T.astype(np.float32)) @ torch.from_numpy(
        np.stack(insides).astype(np.float32))                                     # (J, N)
    total /= count.clamp_(min=1.0)  # nodes no view counts have total 0 and stay 0
    return total.numpy().reshape(J, G, G, G)
