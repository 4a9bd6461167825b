"""Per-person network inputs: the cube grid, LiDAR occupancy and back-projected 2D pose heatmaps.

The cube (edge `edge` m, `grid` nodes per axis, spacing edge/(grid-1)) is centred at the centre of
the person's point bounding box (pipeline.crops.cube_center). Node (i, j, k) sits at
centre - edge/2 + (i, j, k) * spacing: axis order x, y, z (world axes; the cube is not rotated).

Camera evidence. For every view a 2D heatmap per joint is a Gaussian (peak = detection score) at
the detected keypoint, of sigma `sigma` heatmap pixels or, when `sigma_m` is set, of the pixel size
that `sigma_m` metres have at the depth of the cube centre in that view (sigma_m * f / depth): the
back-projected evidence then has the same width in the cube whatever the rig's focal lengths and
distances, like the authors' sigma relative to the person's image size. A fixed pixel sigma makes a
network trained on a far, long-lens rig (basketball: ~0.12 m at 18 m) see 3x sharper evidence on a
near rig (panoptic: ~0.04 m at 5 m), a domain shift of the input itself, at 1/4 image resolution (Camera.scaled). Every
node is projected into every view through sim.geometry (the project's one camera model) and the
heatmaps are sampled bilinearly (torch grid_sample). The volume for joint j is the mean over the
views in which (a) the node projects inside the image and (b) joint j was detected: finite u, v,
score > 0 and inside the image. So a view with no detection of the person, or a joint missing in
one view, is excluded from that joint's average instead of pulling it towards zero (a person seen
by 2 of 4 cameras keeps full-strength evidence). Nodes with no such view get 0.

Heatmaps are rendered only inside the window onto which the cube projects (plus a margin), which
gives exactly the values of the full-image heatmap at the sampled points at a fraction of the cost
(pixels beyond the image border are 0, as in the full-image map that grid_sample pads with zeros).

Everything is built for a whole batch at once in torch (`heatmap_volumes`, `occupancy_volumes`):
the B cubes are projected into all V views in one `CameraTensors.project` call, the windows of
all views are rendered as one padded tensor and sampled by one `grid_sample`. The per-sample
`heatmap_volume` / `lidar_occupancy` are the same code with B = 1.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
import torch.nn.functional as F

from sim.geometry import Camera, CameraTensors, project_uv, stack_cameras


@dataclass
class CubeConfig:
    edge: float = 2.0              # cube edge, metres (paper: 2 m)
    grid: int = 32                 # nodes per axis (paper: 64)
    heatmap_scale: float = 0.25    # heatmap resolution relative to the image (paper: 1/4)
    sigma: float = 2.0             # Gaussian sigma of 2D heatmaps, heatmap pixels (when sigma_m is 0)
    sigma_m: float = 0.0           # > 0: sigma in metres at the cube centre's depth, per view (rig-invariant)
    lidar_features: str = "occupancy"   # occupancy (1 ch) | stats (5: + count, mean offset) | coords (4: + node position)
    orient: str = "world"          # cube axes about the vertical: world | facing (the person's, pipeline.pose.orient)
    orient_jitter: float = 30.0    # deg, facing: turns drawn (training) and spread (test views) around the facing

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
        if self.lidar_features not in LIDAR_FEATURES:
            raise ValueError(f"lidar_features: must be one of {list(LIDAR_FEATURES)}, got {self.lidar_features!r}")
        if self.orient not in ORIENTS:
            raise ValueError(f"orient: must be one of {list(ORIENTS)}, got {self.orient!r}")
        if not (np.isfinite(self.orient_jitter) and 0 <= self.orient_jitter <= 180):
            raise ValueError(f"orient_jitter: must be in [0, 180] degrees, got {self.orient_jitter}")
        if not (np.isfinite(self.sigma_m) and self.sigma_m >= 0):
            raise ValueError(f"sigma_m: must be >= 0 m (0: use sigma in pixels), got {self.sigma_m}")

    @property
    def spacing(self) -> float:
        return self.edge / (self.grid - 1)

    @property
    def lidar_channels(self) -> int:
        return LIDAR_FEATURES[self.lidar_features]


# LiDAR voxel features -> channel count. `stats`: binary occupancy, log(1 + points) / log(1 + 16)
# (how much of the surface the voxel holds: dense near sensors, sparse far away), and the mean
# offset of the voxel's points from its node in voxel units (-0.5..0.5 per axis: the sub-voxel
# position that binary occupancy throws away at 6 cm voxels). `coords`: binary occupancy and the
# node's position in the cube (x, y, z over half the edge, -1..1; CoordConv). The cube is centred
# on the person's points, so this is each node's place relative to them: a fully convolutional
# network sees only local patterns of sparse points and cannot otherwise tell where in the body an
# empty node lies (the hip is inside the body, where no point falls). Measured in docs/pose.md.
LIDAR_FEATURES = {"occupancy": 1, "stats": 5, "coords": 4}
# the cube's axes about the vertical (pipeline/pose/orient.py): the world's, or the person's facing
ORIENTS = ("world", "facing")


@lru_cache(maxsize=8)
def _offsets(edge: float, grid: int) -> np.ndarray:
    a = -edge / 2 + np.arange(grid) * (edge / (grid - 1))
    gx, gy, gz = np.meshgrid(a, a, a, indexing="ij")
    out = np.stack([gx, gy, gz], axis=-1)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def _offsets_torch(edge: float, grid: int) -> torch.Tensor:
    return torch.from_numpy(_offsets(edge, grid).reshape(-1, 3).copy())


def cube_offsets(cfg: CubeConfig) -> np.ndarray:
    """Node positions relative to the cube centre, (G, G, G, 3), indexed [x, y, z] (read-only)."""
    return _offsets(float(cfg.edge), int(cfg.grid))


def cube_nodes(center, cfg: CubeConfig) -> np.ndarray:
    """World positions of the cube's nodes, (G, G, G, 3)."""
    return cube_offsets(cfg) + np.asarray(center, dtype=np.float64).reshape(3)


def lidar_occupancy(points: np.ndarray, center, cfg: CubeConfig) -> np.ndarray:
    """Binary occupancy (G, G, G) float32 for one person (channel 0 of `occupancy_volumes`, B = 1)."""
    pts = torch.as_tensor(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    return occupancy_volumes(pts, torch.zeros(len(pts), dtype=torch.int64),
                             torch.as_tensor(np.asarray(center, np.float64).reshape(1, 3)), cfg)[0, 0].numpy()


def occupancy_volumes(points: torch.Tensor, batch_index: torch.Tensor, centers: torch.Tensor,
                      cfg: CubeConfig) -> torch.Tensor:
    """LiDAR volumes (B, C, G, G, G) float32, C = cfg.lidar_channels. Channel 0 is the binary
    occupancy: 1 at the node nearest to each point inside its sample's cube; `stats` adds the
    point count and mean offset, `coords` the node positions (LIDAR_FEATURES). points (M, 3)
    float64 of all samples, batch_index (M,) the sample of each, centers (B, 3). Points outside
    the cube and non-finite points are ignored; a sample with no points gets an empty occupancy
    (the network then relies on camera evidence)."""
    B, G, C = int(centers.shape[0]), int(cfg.grid), cfg.lidar_channels
    out = torch.zeros((C, B * G ** 3), dtype=torch.float32, device=centers.device)
    pts = points.to(torch.float64)
    keep = torch.isfinite(pts).all(1)
    pts, bi = pts[keep], batch_index[keep]
    if len(pts):
        # torch.round rounds half to even, as np.rint did: the same node for a point on a midpoint
        rel = (pts - centers.to(torch.float64)[bi] + cfg.edge / 2) / cfg.spacing
        idx = torch.round(rel).to(torch.int64)
        ok = ((idx >= 0) & (idx < G)).all(1)
        idx, bi, rel = idx[ok], bi[ok], rel[ok]
        flat = ((bi * G + idx[:, 0]) * G + idx[:, 1]) * G + idx[:, 2]
        out[0, flat] = 1.0
        if cfg.lidar_features == "stats":
            count = torch.zeros(B * G ** 3, dtype=torch.float64).index_add_(0, flat, torch.ones(len(flat), dtype=torch.float64))
            offset = torch.zeros((B * G ** 3, 3), dtype=torch.float64).index_add_(0, flat, rel - idx)
            out[1] = (torch.log1p(count) / np.log1p(16.0)).to(torch.float32)
            out[2:5] = (offset / count.clamp(min=1.0)[:, None]).T.to(torch.float32)
    out = out.reshape(C, B, G, G, G).transpose(0, 1).contiguous()
    if cfg.lidar_features == "coords":
        # the same for every sample and set with or without points (a crop with no points still
        # has its cube, placed at the box centre)
        pos = _offsets_torch(float(cfg.edge), G).T.reshape(3, G, G, G) / (cfg.edge / 2)
        out[:, 1:4] = pos.to(device=out.device, dtype=out.dtype)
    return out


def _valid_keypoints(cams: CameraTensors, det2d: torch.Tensor) -> torch.Tensor:
    """(B, V, J) bool: keypoint finite, score > 0 (and finite) and inside its image."""
    ok = torch.isfinite(det2d).all(-1) & (torch.nan_to_num(det2d[..., 2]) > 0)
    return ok & cams.in_image(torch.nan_to_num(det2d[..., :2], nan=-1e9))


_CORNERS = torch.tensor([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                        dtype=torch.float64)


# a per-view metric sigma is kept within these heatmap-pixel bounds (a cube almost at the camera
# would otherwise ask for a Gaussian wider than the image, one far away for a sub-pixel spike)
_SIGMA_PX_RANGE = (0.5, 32.0)


def view_sigmas(small: CameraTensors, centers: torch.Tensor, cfg: CubeConfig) -> torch.Tensor:
    """(B, V) Gaussian sigma in heatmap pixels of each view: `cfg.sigma`, or with `cfg.sigma_m` the
    size of sigma_m metres at the depth of the cube centre in that (scaled) camera."""
    B, V = small.batch_size, small.num_views
    if not cfg.sigma_m > 0:
        return torch.full((B, V), float(cfg.sigma), dtype=torch.float64)
    c = centers.to(torch.float64)
    depth = torch.einsum("bvij,bj->bvi", small.R.to(torch.float64), c)[..., 2] + small.t.to(torch.float64)[..., 2]
    f = 0.5 * (small.K[..., 0, 0] + small.K[..., 1, 1]).to(torch.float64)
    sig = cfg.sigma_m * f / depth.clamp(min=1e-6)
    sig = sig.clamp(*_SIGMA_PX_RANGE)
    return torch.where(depth > 0, sig, torch.full_like(sig, float(cfg.sigma)))


def _windows(cams_s: CameraTensors, centers: torch.Tensor, cfg: CubeConfig, margin) -> torch.Tensor:
    """(B, V, 4) int64 pixel windows [u0, u1) x [v0, v1) of the scaled images onto which each cube
    projects (plus `margin`, an int or a (B, V) tensor), clipped to the image; the whole image
    where the cube straddles the camera plane."""
    corners = centers.to(torch.float64)[:, None, :] + _CORNERS * (cfg.edge / 2)
    uv, _ = cams_s.project(corners)                                       # (B, V, 8, 2)
    W = cams_s.size[..., 0].to(torch.float64)
    H = cams_s.size[..., 1].to(torch.float64)
    finite = torch.isfinite(uv).all(-1).all(-1)
    uvf = torch.nan_to_num(uv)
    u0 = torch.minimum(torch.clamp(torch.floor(uvf[..., 0].amin(-1)) - margin, min=0), W)
    u1 = torch.minimum(torch.clamp(torch.ceil(uvf[..., 0].amax(-1)) + margin + 1, min=0), W)
    v0 = torch.minimum(torch.clamp(torch.floor(uvf[..., 1].amin(-1)) - margin, min=0), H)
    v1 = torch.minimum(torch.clamp(torch.ceil(uvf[..., 1].amax(-1)) + margin + 1, min=0), H)
    zero = torch.zeros_like(W)
    win = torch.stack([torch.where(finite, u0, zero), torch.where(finite, u1, W),
                       torch.where(finite, v0, zero), torch.where(finite, v1, H)], -1)
    return win.to(torch.int64)


def _render(kp, scores, u0, v0, width: int, height: int, sigma, u_end, v_end) -> torch.Tensor:
    """(M, J, height, width) float32 Gaussian heatmaps of M windows whose top-left pixels are
    (u0, v0) (M,); columns >= u_end and rows >= v_end (the image border) are 0. kp (M, J, 2) in
    scaled pixels (NaN allowed: all-zero map), scores (M, J), sigma a float or (M,) per window."""
    kp = torch.nan_to_num(kp.to(torch.float64), nan=-1e9)
    sigma = torch.as_tensor(sigma, dtype=torch.float64).reshape(-1, 1, 1)
    us = u0[:, None].to(torch.float64) + torch.arange(width, dtype=torch.float64)      # (M, W)
    vs = v0[:, None].to(torch.float64) + torch.arange(height, dtype=torch.float64)     # (M, H)
    gu = torch.exp(-((us[:, None, :] - kp[..., :1]) ** 2) / (2 * sigma ** 2))          # (M, J, W)
    gv = torch.exp(-((vs[:, None, :] - kp[..., 1:2]) ** 2) / (2 * sigma ** 2))         # (M, J, H)
    gu = gu * (us < u_end[:, None].to(torch.float64))[:, None, :]
    gv = gv * (vs < v_end[:, None].to(torch.float64))[:, None, :]
    gv = gv * scores.to(torch.float64)[..., None]
    return (gv.to(torch.float32)[..., :, None] * gu.to(torch.float32)[..., None, :])


def heatmap_volume(cameras: list[Camera], det2d: np.ndarray, center, cfg: CubeConfig) -> np.ndarray:
    """Back-projected heatmap volume (J, G, G, G) float32 for one person (see module docstring;
    `heatmap_volumes` with B = 1). cameras: full-resolution cameras; det2d (V, J, 3)
    full-resolution [u, v, score], NaN allowed."""
    det2d = np.asarray(det2d, dtype=np.float64)
    if det2d.ndim != 3 or det2d.shape[0] != len(cameras) or det2d.shape[2] != 3:
        raise ValueError(f"det2d: expected ({len(cameras)}, J, 3), got {det2d.shape}")
    return heatmap_volumes(stack_cameras([cameras]), torch.as_tensor(det2d)[None],
                           torch.as_tensor(np.asarray(center, np.float64).reshape(1, 3)), cfg)[0].numpy()


# a view whose window exceeds this multiple of the batch's median window side is rendered on its
# own instead of growing every view's padded window (a cube next to a camera covers its image)
_WINDOW_OUTLIER = 2.0


def heatmap_volumes(cams: CameraTensors, det2d: torch.Tensor, centers: torch.Tensor,
                    cfg: CubeConfig) -> torch.Tensor:
    """Back-projected heatmap volumes (B, J, G, G, G) float32 of a batch (see module docstring).

    cams: the full-resolution cameras of the B samples (padded views are ignored); det2d
    (B, V, J, 3) full-resolution [u, v, score], NaN / score 0 where missing; centers (B, 3)."""
    if det2d.dim() != 4 or tuple(det2d.shape[:2]) != (cams.batch_size, cams.num_views) or det2d.shape[3] != 3:
        raise ValueError(f"det2d: expected ({cams.batch_size}, {cams.num_views}, J, 3), "
                         f"got {tuple(det2d.shape)}")
    B, V, J = det2d.shape[:3]
    G = int(cfg.grid)
    det2d = det2d.to(torch.float64)
    centers = centers.to(torch.float64)
    valid = _valid_keypoints(cams, det2d)                                  # (B, V, J)
    small = cams.scaled(cfg.heatmap_scale)
    # float32 nodes: half the projection cost, and far below the heatmaps' pixel precision
    offsets = _offsets_torch(float(cfg.edge), int(cfg.grid))            # (N, 3) float64
    nodes = (centers[:, None, :] + offsets).to(torch.float32)            # (B, N, 3)
    small32 = small.to(torch.float32)
    pu, pv, _, safe = project_uv(nodes[:, None], small32.K, small32.R, small32.t, small32.dist)
    W = small32.size[..., 0, None].to(torch.float32)
    H = small32.size[..., 1, None].to(torch.float32)
    # Camera.in_image's rule, on the separate coordinates (behind the camera -> outside)
    inside = safe & (pu >= -0.5) & (pu <= W - 0.5) & (pv >= -0.5) & (pv <= H - 0.5) & small.valid[..., None]
    sigmas = view_sigmas(small, centers, cfg)                              # (B, V)
    margin = torch.ceil(3 * sigmas) + 1
    win = _windows(small, centers, cfg, margin)                            # (B, V, 4)
    ww, wh = win[..., 1] - win[..., 0], win[..., 3] - win[..., 2]
    # a view enters only with a detection of this person and some node in its image
    include = valid.any(-1) & inside.any(-1) & (ww >= 2) & (wh >= 2) & cams.valid
    total = torch.zeros((B, J, G ** 3), dtype=torch.float32)
    views = include.nonzero()                                              # (M, 2) [b, v]
    if len(views):
        bi, vi = views[:, 0], views[:, 1]
        kp = (det2d[bi, vi, :, :2] + 0.5) * cfg.heatmap_scale - 0.5        # full-res -> heatmap px
        scores = torch.where(valid[bi, vi], det2d[bi, vi, :, 2], torch.zeros(()))
        w_m, h_m = ww[bi, vi], wh[bi, vi]
        cap_w = _WINDOW_OUTLIER * float(w_m.double().median())
        cap_h = _WINDOW_OUTLIER * float(h_m.double().median())
        common = (w_m <= cap_w) & (h_m <= cap_h)
        groups = [common.nonzero()[:, 0]] + [m[None] for m in (~common).nonzero()[:, 0]]
        for g in groups:
            if len(g) == 0:
                continue
            b, v = bi[g], vi[g]
            u0, u1, v0, v1 = win[b, v].unbind(-1)
            Wg, Hg = int(w_m[g].max()), int(h_m[g].max())
            hm = _render(kp[g], scores[g], u0, v0, Wg, Hg, sigmas[b, v],
                         small.size[b, v, 0], small.size[b, v, 1])        # (M, J, Hg, Wg)
            # align_corners=True: -1 and +1 are the centres of the window's first and last pixels;
            # nodes outside the image (or behind the camera) are sent far outside the grid -> 0
            ins = inside[b, v]
            gx = torch.where(ins, (pu[b, v] - u0[:, None].float()) * (2.0 / (Wg - 1)) - 1, -10.0)
            gy = torch.where(ins, (pv[b, v] - v0[:, None].float()) * (2.0 / (Hg - 1)) - 1, -10.0)
            grid = torch.stack([gx, gy], -1)                               # (M, N, 2)
            sampled = F.grid_sample(hm, grid[:, None], mode="bilinear", padding_mode="zeros",
                                    align_corners=True)[:, :, 0]           # (M, J, N)
            total.index_add_(0, b, sampled)
    # nodes that no view counts have total 0 and stay 0
    count = torch.einsum("bvj,bvn->bjn", (valid & include[..., None]).to(torch.float32),
                         inside.to(torch.float32))
    total /= count.clamp_(min=1.0)
    return total.reshape(B, J, G, G, G)
