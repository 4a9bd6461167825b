"""PointPillars for the person class, plain PyTorch (CPU and GPU), with a centre-based head.

points -> pillars (vectorised voxelisation: per-cell counts + a lookup table) -> per-point features ->
shared linear + BN + ReLU -> max per pillar (scatter_reduce) -> scatter to a BEV pseudo-image ->
2-stage 2D backbone (strides 2 and 4, upsampled and concatenated at stride 2) -> heads:
a person-centre heatmap and per-cell box regression (sub-cell offset, centre height above ground,
log l/w/h, sin/cos of 2*yaw) -> peak picking -> rotated-BEV NMS -> point-based box refinement
(refine.py: centre, bottom and top) -> the point-support check (support.py, `detect.support`:
boxes with nothing inside, or on a thin stem under a wide top, are dropped) -> the second-stage
PointNet (refine_net.py: the whole box) when the checkpoint holds one.

Translation invariance (a choice, see docs/detection.md): the per-point features are the height
above the estimated ground and offsets to the pillar's centre and point mean, never absolute x/y,
so a model trained on one court layout runs on any x/y range (the range is an inference setting)."""
from __future__ import annotations

import warnings
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .boxes import rotated_nms
from .refine import SortedPoints, refine_boxes
from .refine_net import BoxRefinerNet, PointwiseRefiner, refine_with_net
from .support import supported
from .config import DetectorConfig
from .ground import GroundPlane, estimate_ground, sanitize_points
from sim.config import ConfigError
from sim.errors import UserError, one_line

NUM_REG = 8          # dx, dy, z above ground, log l, log w, log h, sin 2yaw, cos 2yaw


@dataclass
class PreparedCloud:
    """One cloud cropped to the configured range, with heights relative to its ground plane."""
    xyz: np.ndarray            # (n, 3) float32 world, inside the range
    height: np.ndarray         # (n,) float32 height above ground
    intensity: np.ndarray      # (n,) float32 (zeros when absent)
    ground: GroundPlane
    num_input: int             # finite input points before the crop


def prepare_cloud(points, intensity, cfg: DetectorConfig, ground: GroundPlane | None = None,
                  name: str = "points") -> PreparedCloud:
    xyz, inten = sanitize_points(points, intensity, name=name)
    (x0, x1), (y0, y1) = cfg.x_range, cfg.y_range
    in_xy = (xyz[:, 0] >= x0) & (xyz[:, 0] < x1) & (xyz[:, 1] >= y0) & (xyz[:, 1] < y1)
    xyz_in = xyz[in_xy]
    inten_in = inten[in_xy] if inten is not None else np.zeros(len(xyz_in), dtype=np.float32)
    if ground is None:
        ground = estimate_ground(xyz_in, iterations=cfg.ground_ransac_iters,
                                 threshold=cfg.ground_ransac_threshold, seed=cfg.seed)
    height = ground.height(xyz_in).astype(np.float32)
    in_z = (height >= cfg.z_range[0]) & (height < cfg.z_range[1])
    return PreparedCloud(xyz=xyz_in[in_z], height=height[in_z], intensity=inten_in[in_z],
                         ground=ground, num_input=len(xyz))


class PillarInput(NamedTuple):
    features: torch.Tensor         # (M, F) per above-ground point
    pillar_of_point: torch.Tensor  # (M,) pillar index of each point
    pillar_cells: torch.Tensor     # (P,) flat BEV cell (b * ny * nx + iy * nx + ix) per pillar
    ground_count: torch.Tensor     # (B * ny * nx,) floor points per BEV cell
    # (nx, ny) of the grid the inputs were built on: the network is convolutional, so it runs on
    # any grid, e.g. one moved or grown over another site's area (pipeline.detect.covering)
    grid: tuple[int, int]


def point_features(clouds: list[PreparedCloud], cfg: DetectorConfig, device="cpu") -> PillarInput:
    """Pillar inputs for a batch of clouds.

    Points lower than `cfg.ground_cut` above the ground (the floor: ~80 % of a court frame) skip
    the per-point network and only feed a per-cell count channel, which keeps the visibility cue
    (floor seen / shadowed) at a fifth of the cost."""
    nx, ny = cfg.grid_shape
    xy = torch.from_numpy(np.concatenate([c.xyz[:, :2] for c in clouds])).to(device)
    h = torch.from_numpy(np.concatenate([c.height for c in clouds])).to(device)
    it = torch.from_numpy(np.concatenate([c.intensity for c in clouds])).to(device)
    bidx = torch.from_numpy(np.concatenate([np.full(len(c.xyz), b, dtype=np.int64)
                                            for b, c in enumerate(clouds)])).to(device)
    origin = torch.tensor([cfg.x_range[0], cfg.y_range[0]], device=device, dtype=xy.dtype)
    cell = ((xy - origin) / cfg.pillar_size).floor().long()
    cell[:, 0].clamp_(0, nx - 1)
    cell[:, 1].clamp_(0, ny - 1)
    flat = (bidx * ny + cell[:, 1]) * nx + cell[:, 0]
    num_cells = len(clouds) * ny * nx
    is_floor = h < cfg.ground_cut
    ground_count = torch.zeros(num_cells, device=device).index_add_(
        0, flat[is_floor], torch.ones(int(is_floor.sum()), device=device))
    body = ~is_floor
    xy, h, it, cell, flat = xy[body], h[body], it[body], cell[body], flat[body]
    # occupied cells without sorting: a count per BEV cell, then a cell -> pillar lookup table
    cell_count = torch.zeros(num_cells, device=device).index_add_(0, flat, torch.ones_like(h))
    pillar_cells = torch.nonzero(cell_count, as_tuple=True)[0]
    num_pillars = len(pillar_cells)
    lookup = torch.empty(num_cells, dtype=torch.long, device=device)
    lookup[pillar_cells] = torch.arange(num_pillars, device=device)
    pillar_of_point = lookup[flat]
    count = cell_count[pillar_cells]
    xyz_local = torch.cat([xy, h[:, None]], dim=1)
    sums = torch.zeros(num_pillars, 3, device=device).index_add_(0, pillar_of_point, xyz_local)
    mean = sums / count[:, None]
    pillar_centre = (cell.to(xy.dtype) + 0.5) * cfg.pillar_size + origin
    if cfg.density_features == "relative":
        # occupancy relative to the densest pillar within 2 pillars: the same for a person seen by
        # a dense LiDAR up close and by a sparse one far away
        local = F.max_pool2d(cell_count.view(len(clouds), 1, ny, nx), 5, 1, 2).flatten()
        occupancy = (count / local[pillar_cells])[pillar_of_point][:, None]
    else:
        occupancy = torch.log1p(count[pillar_of_point])[:, None] / 4.0
    features = [h[:, None] / 2.0,                                            # height above ground
                (xyz_local - mean[pillar_of_point]) / cfg.pillar_size,       # offset to point mean
                (xy - pillar_centre) / cfg.pillar_size,                      # offset to pillar centre
                occupancy]                                                   # pillar occupancy
    if cfg.use_intensity:
        features.append(it[:, None])
    return PillarInput(torch.cat(features, dim=1), pillar_of_point, pillar_cells, ground_count, (nx, ny))


def num_point_features(cfg: DetectorConfig) -> int:
    return 7 + int(cfg.use_intensity)


def _conv(cin, cout, stride=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True))


class PointPillarsNet(nn.Module):
    def __init__(self, cfg: DetectorConfig):
        super().__init__()
        self.cfg = cfg
        c0, (c1, c2), ch = cfg.pfn_channels, cfg.backbone_channels, cfg.head_channels
        self.pfn = nn.Sequential(nn.Linear(num_point_features(cfg), c0, bias=False),
                                 nn.BatchNorm1d(c0), nn.ReLU(inplace=True))
        self.block1 = nn.Sequential(_conv(c0 + 1, c1, 2), _conv(c1, c1), _conv(c1, c1))
        self.block2 = nn.Sequential(_conv(c1, c2, 2), _conv(c2, c2), _conv(c2, c2))
        self.up2 = nn.Sequential(nn.ConvTranspose2d(c2, c1, 2, 2, bias=False), nn.BatchNorm2d(c1),
                                 nn.ReLU(inplace=True))
        self.neck = _conv(2 * c1, ch)
        self.heatmap = nn.Conv2d(ch, 1, 1)
        self.regression = nn.Conv2d(ch, NUM_REG, 1)
        nn.init.constant_(self.heatmap.bias, -4.0)   # focal-loss prior: most cells are background

    def forward(self, inputs: PillarInput, batch_size: int):
        nx, ny = inputs.grid
        per_point = self.pfn(inputs.features)
        pillars = torch.zeros(len(inputs.pillar_cells), per_point.shape[1], device=per_point.device,
                              dtype=per_point.dtype)
        index = inputs.pillar_of_point[:, None].expand_as(per_point)
        # features are >= 0 after the ReLU, so a zero initial value is a neutral start for max
        pillars = pillars.scatter_reduce(0, index, per_point, reduce="amax", include_self=True)
        canvas = torch.zeros(batch_size * ny * nx, pillars.shape[1], device=per_point.device,
                             dtype=pillars.dtype)
        canvas = canvas.index_copy(0, inputs.pillar_cells, pillars)
        if self.cfg.density_features == "relative":
            # floor count over the local maximum (9 x 9 cells): lit / shadowed, not how dense
            g = inputs.ground_count.view(batch_size, 1, ny, nx)
            floor = (g / F.max_pool2d(g, 9, 1, 4).clamp_min(1.0)).reshape(-1, 1)
        else:
            floor = torch.log1p(inputs.ground_count)[:, None] / 4.0
        canvas = torch.cat([canvas, floor.to(canvas.dtype)], dim=1)
        canvas = canvas.view(batch_size, ny, nx, -1).permute(0, 3, 1, 2)
        x1 = self.block1(canvas)
        x2 = self.up2(self.block2(x1))
        x = self.neck(torch.cat([x1, x2], dim=1))
        return self.heatmap(x), self.regression(x)


@dataclass
class Detections:
    boxes: np.ndarray      # (K, 7) float64
    scores: np.ndarray     # (K,) float64

    def __len__(self):
        return len(self.scores)


def empty_detections() -> Detections:
    return Detections(np.zeros((0, 7)), np.zeros(0))


def decode(heatmap: torch.Tensor, regression: torch.Tensor, cfg: DetectorConfig,
           grounds: list[GroundPlane]) -> list[Detections]:
    """Peaks of the centre heatmap (3x3 local maxima above the score threshold) -> boxes -> NMS."""
    cell = cfg.pillar_size * cfg.output_stride
    scores = torch.sigmoid(heatmap)
    peaks = scores == F.max_pool2d(scores, 3, 1, 1)
    out = []
    for b in range(heatmap.shape[0]):
        s = torch.where(peaks[b, 0], scores[b, 0], torch.zeros_like(scores[b, 0]))
        flat = s.flatten()
        k = min(cfg.max_detections * 2, flat.numel())
        top, idx = flat.topk(k)
        keep = top > cfg.score_threshold
        top, idx = top[keep], idx[keep]
        if len(idx) == 0:
            out.append(empty_detections())
            continue
        width = heatmap.shape[-1]
        iy, ix = (idx // width).double(), (idx % width).double()
        reg = regression[b].flatten(1)[:, idx].double()
        cx = cfg.x_range[0] + (ix + reg[0]) * cell
        cy = cfg.y_range[0] + (iy + reg[1]) * cell
        dims = reg[3:6].clamp(-3, 2).exp()
        yaw = 0.5 * torch.atan2(reg[6], reg[7])
        cx_np, cy_np = cx.cpu().numpy(), cy.cpu().numpy()
        cz = grounds[b].z_at(cx_np, cy_np) + reg[2].cpu().numpy()
        boxes = np.stack([cx_np, cy_np, cz, *dims.cpu().numpy(), yaw.cpu().numpy()], axis=1)
        scores_np = top.double().cpu().numpy()
        kept = rotated_nms(boxes, scores_np, cfg.nms_iou)[: cfg.max_detections]
        out.append(Detections(boxes[kept], scores_np[kept]))
    return out


class PointPillarsDetector:
    """Inference wrapper: `detector(points, intensity=None) -> Detections` (world-frame boxes)."""

    def __init__(self, model: PointPillarsNet, cfg: DetectorConfig, device="cpu", fuse: bool = True,
                 refiner: BoxRefinerNet | None = None):
        self.model = model.to(device).eval()
        if fuse:
            self.model = fuse_batchnorm(self.model)
        self.cfg = cfg
        self.device = device
        self.refiner = None if refiner is None else (PointwiseRefiner(refiner) if fuse else refiner.eval())

    @torch.no_grad()
    def __call__(self, points, intensity=None, ground: GroundPlane | None = None) -> Detections:
        cloud = prepare_cloud(points, intensity, self.cfg, ground)
        if len(cloud.xyz) == 0:
            if cloud.num_input:
                warnings.warn(f"points: none of the {cloud.num_input} points lies in the configured "
                              f"range x {self.cfg.x_range}, y {self.cfg.y_range}, height "
                              f"{self.cfg.z_range} above ground; no detections", RuntimeWarning,
                              stacklevel=2)
            return empty_detections()
        heatmap, regression = self.model(point_features([cloud], self.cfg, self.device), 1)
        found = decode(heatmap, regression, self.cfg, [cloud.ground])[0]
        if not len(found) or not (self.cfg.refine_boxes or self.refiner is not None or self.cfg.support.enabled):
            return found
        body = cloud.height >= self.cfg.ground_cut
        body_points = SortedPoints.of(cloud.xyz[body], cloud.height[body])   # once for every refinement
        if self.cfg.refine_boxes:
            found = refine_boxes(found, cloud, self.cfg.ground_cut, self.cfg.refine_margin, points=body_points)
        if self.cfg.support.enabled:
            # before the second stage: the refiner changes boxes, never which ones there are (and
            # spends nothing on the dropped ones)
            keep = supported(found.boxes, body_points, cloud.ground.z_at, self.cfg.support)
            found = Detections(found.boxes[keep], found.scores[keep])
        if self.refiner is not None and len(found):
            boxes = found.boxes
            for _ in range(self.cfg.refiner.passes):
                boxes = refine_with_net(self.refiner, self.cfg.refiner, boxes, body_points, cloud.ground.z_at)
            found = Detections(boxes, found.scores)
        return found


def fuse_batchnorm(model: nn.Module) -> nn.Module:
    """An inference copy with every BatchNorm folded into the preceding conv / linear layer of its
    nn.Sequential (same outputs up to float rounding; BatchNorm was ~20 % of the CPU forward time)."""
    import copy

    from torch.nn.utils.fusion import fuse_conv_bn_eval, fuse_linear_bn_eval
    fused = copy.deepcopy(model).eval()
    for seq in fused.modules():
        if not isinstance(seq, nn.Sequential):
            continue
        for i in range(len(seq) - 1):
            layer, norm = seq[i], seq[i + 1]
            if isinstance(norm, (nn.BatchNorm1d, nn.BatchNorm2d)):
                if isinstance(layer, nn.ConvTranspose2d):
                    seq[i] = fuse_conv_bn_eval(layer, norm, transpose=True)
                elif isinstance(layer, nn.Conv2d):
                    seq[i] = fuse_conv_bn_eval(layer, norm)
                elif isinstance(layer, nn.Linear):
                    seq[i] = fuse_linear_bn_eval(layer, norm)
                else:
                    continue
                seq[i + 1] = nn.Identity()
    return fused


def build_model(cfg: DetectorConfig) -> PointPillarsNet:
    torch.manual_seed(cfg.seed)
    return PointPillarsNet(cfg.validate())


MODEL_SHAPE_KEYS = ("pillar_size", "ground_cut", "use_intensity", "pfn_channels", "backbone_channels", "head_channels",
                    "z_range", "density_features")


def load_detector(path, device="cpu", **overrides) -> PointPillarsDetector:
    """Load weights written by `train_detector`. `overrides` may change inference settings (the
    x/y range, score threshold, NMS); fields that change the network's shape cannot be overridden."""
    from pipeline.checkpoints import load_checkpoint_file

    state = load_checkpoint_file(path, "detector", required=("model", "config"), map_location=device)
    if not isinstance(state["config"], dict):
        raise UserError(f"{path}: not a detector checkpoint ('config' is not a mapping)")
    known = {f.name for f in fields(DetectorConfig)}
    stale = sorted(set(state["config"]) - known)
    if stale:       # settings of an older version of this package: ignored, not fatal
        warnings.warn(f"{path}: ignoring unknown saved settings {stale}", RuntimeWarning, stacklevel=2)
    values = {k: v for k, v in state["config"].items() if k in known}
    for key in overrides:
        if key in MODEL_SHAPE_KEYS:
            raise ConfigError(f"{key}: changes the network's shape; cannot override at load time")
    try:
        DetectorConfig.from_dict(values)
    except (UserError, TypeError) as err:
        raise UserError(f"{path}: the saved detector settings are invalid ({one_line(err)})") from None
    for key, value in overrides.items():     # nested sections (refiner, cluster) are merged
        values[key] = {**values[key], **value} if isinstance(value, dict) and isinstance(values.get(key), dict) else value
    cfg = DetectorConfig.from_dict(values)
    model = PointPillarsNet(cfg)
    try:
        model.load_state_dict(state["model"])
    except (RuntimeError, TypeError, AttributeError) as err:
        raise UserError(f"{path}: the saved weights do not fit the saved settings "
                        f"({one_line(err)[:160]})") from None
    refiner = None
    if state.get("refiner") is not None and cfg.refiner.enabled:
        refiner = BoxRefinerNet(cfg.refiner)
        try:
            refiner.load_state_dict(state["refiner"])
        except RuntimeError:
            raise UserError(f"{path}: the saved box refiner does not match detect.refiner "
                             f"(width {cfg.refiner.width}); do not override its shape at load time") from None
    return PointPillarsDetector(model, cfg, device, refiner=refiner)


def grid_cell_size(cfg: DetectorConfig) -> float:
    return cfg.pillar_size * cfg.output_stride


def heatmap_shape(cfg: DetectorConfig) -> tuple[int, int]:
    nx, ny = cfg.grid_shape
    return ny // cfg.output_stride, nx // cfg.output_stride


