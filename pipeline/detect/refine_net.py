"""Second stage of the detector: a small PointNet that re-estimates each box from the points
around it (centre, length, width, height, yaw).

Why: AP70 is limited by the footprint, not by finding people (docs/detection.md: on the train
split, oracle AP70 3D goes 18 -> 71 with the true l, w and yaw; PointPillars' yaw is off by 17.5
degrees on average, read from a 0.32 m heatmap cell). Two-stage detectors refine on the points of
each proposal; this is that stage at its smallest.

Input: the body points (above `ground_cut`) within the proposal's footprint grown by
`crop_margin`, in the proposal's frame: u along its yaw, v across, height above the ground minus
0.9 m; `num_points` of them (a random subset in training, evenly spaced at inference; repeated when
fewer). Output: du, dv (the centre offset in the proposal frame), log l, log w, sin / cos of
2 x (yaw - proposal yaw) (so the yaw correction lives in (-90, 90] degrees like the box symmetry),
the box centre's height above the ground minus 0.9 m and log h; `refine_height: false` keeps the
point-based z and h of refine.py instead. At inference each box is read `views` times (2: also in
its frame turned by 180 degrees, the same box; the predictions averaged), `passes` times over.
Training proposals are ground-truth boxes perturbed like the detector's measured errors (centre,
yaw with a fraction drawn uniformly in +-90 deg, l / w log-normal), with a random rotation about
the person and point dropout, so the stage is trained on every labelled person of the training
frames independently of PointPillars (and can be retrained alone).
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
from tqdm import tqdm

from sim.errors import UserError
from sim.geometry import from_box_frame, to_box_frame
from sim.rng import rng_for

from .config import RefinerConfig
from .refine import SortedPoints

NUM_OUT = 8          # du, dv, log l, log w, sin 2dyaw, cos 2dyaw, centre z above ground - 0.9, log h
HEIGHT_OFFSET = 0.9  # m subtracted from heights above ground: inputs centred on a standing person
REACH = 1.0          # m; training keeps the points within this BEV distance of each person


class BoxRefinerNet(nn.Module):
    """PointNet: shared per-point MLP (3 -> w -> 2w -> 4w), max-pool, MLP head -> NUM_OUT."""

    def __init__(self, cfg: RefinerConfig):
        super().__init__()
        w = cfg.width
        self.points = nn.Sequential(
            nn.Conv1d(3, w, 1), nn.BatchNorm1d(w), nn.ReLU(inplace=True),
            nn.Conv1d(w, 2 * w, 1), nn.BatchNorm1d(2 * w), nn.ReLU(inplace=True),
            nn.Conv1d(2 * w, 4 * w, 1), nn.BatchNorm1d(4 * w), nn.ReLU(inplace=True))
        self.head = nn.Sequential(nn.Linear(4 * w, 2 * w), nn.ReLU(inplace=True), nn.Linear(2 * w, NUM_OUT))

    def forward(self, x: torch.Tensor) -> torch.Tensor:          # x (B, N, 3)
        return self.head(self.points(x.transpose(1, 2)).max(dim=2).values)


class PointwiseRefiner(nn.Module):
    """The inference form of a trained BoxRefinerNet, the same function: BatchNorms folded into the
    1x1 convolutions, which become Linear layers on (B, N, C). Why: on CPU a 1x1 Conv1d runs as a
    convolution, a Linear as one GEMM (docs/detection.md: ~12 ms less per detected frame)."""

    def __init__(self, net: BoxRefinerNet):
        super().__init__()
        from torch.nn.utils.fusion import fuse_conv_bn_eval
        net = net.eval()
        layers = []
        for i in range(0, len(net.points), 3):                # (Conv1d, BatchNorm1d, ReLU) blocks
            conv = fuse_conv_bn_eval(net.points[i], net.points[i + 1])
            linear = nn.Linear(conv.in_channels, conv.out_channels)
            with torch.no_grad():
                linear.weight.copy_(conv.weight[:, :, 0])
                linear.bias.copy_(conv.bias)
            layers += [linear, nn.ReLU(inplace=True)]
        self.points = nn.Sequential(*layers)
        self.head = copy.deepcopy(net.head)
        self.eval()

    def forward(self, x: torch.Tensor) -> torch.Tensor:          # x (B, N, 3)
        return self.head(self.points(x).max(dim=1).values)


def build_refiner(cfg: RefinerConfig, seed: int) -> BoxRefinerNet:
    torch.manual_seed(seed)
    return BoxRefinerNet(cfg.validate())


# ------------------------------------------------------------------------------ the one geometry
def proposal_frame_points(xyz: np.ndarray, height: np.ndarray, box, margin: float,
                          max_height: float | None = None) -> np.ndarray:
    """Points (n, 3) [u, v, height - HEIGHT_OFFSET] inside `box`'s footprint grown by `margin`,
    in the box's frame (u along its yaw). xyz (N, 3) world, height (N,) above ground; with
    `max_height`, points higher than it above the ground are left out."""
    local = to_box_frame(xyz[:, :2], box[6], box[:2])
    u, v = local[:, 0], local[:, 1]
    keep = (np.abs(u) <= box[3] / 2 + margin) & (np.abs(v) <= box[4] / 2 + margin)
    if max_height is not None:
        keep &= height <= max_height
    return np.stack([u[keep], v[keep], height[keep] - HEIGHT_OFFSET], axis=1).astype(np.float32)


def sample_points(points: np.ndarray, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """Exactly n rows: a random subset (rng given) or evenly spaced ones; repeated when fewer."""
    if rng is not None:
        return points[rng.choice(len(points), n, replace=len(points) < n)]
    idx = np.linspace(0, len(points) - 1, n).round().astype(int) if len(points) >= n else np.resize(
        np.arange(len(points)), n)
    return points[idx]


def refinement_target(truth, proposal, ground_z: float) -> np.ndarray:
    """What the network regresses for `proposal` given the true box and the ground height there."""
    u, v = to_box_frame(np.asarray(truth[:2]), proposal[6], np.asarray(proposal[:2]))
    dyaw = 2.0 * (truth[6] - proposal[6])
    return np.array([u, v, math.log(max(truth[3], 1e-3)),
                     math.log(max(truth[4], 1e-3)), math.sin(dyaw), math.cos(dyaw),
                     truth[2] - ground_z - HEIGHT_OFFSET, math.log(max(truth[5], 1e-3))], np.float32)


def apply_refinement(proposal, out, ground_z: float, height: bool = True) -> np.ndarray:
    """The refined box: `refinement_target`'s inverse (z and h kept unless `height`)."""
    box = np.array(proposal, dtype=np.float64)
    box[:2] += from_box_frame(np.asarray(out[:2]), proposal[6])
    box[3], box[4] = math.exp(min(out[2], 1.0)), math.exp(min(out[3], 1.0))
    box[6] = proposal[6] + 0.5 * math.atan2(out[4], out[5])
    if height:
        box[2], box[5] = ground_z + HEIGHT_OFFSET + out[6], math.exp(min(out[7], 1.5))
    return box


def own_points(xyz: np.ndarray, height: np.ndarray, centre, others, reach: float):
    """(xyz, height) without the points nearer (bird's-eye) one of the `others` centres (M, 2)
    than `centre`: a neighbour's body is not read as part of this person. Only the others within
    2 `reach` of the centre can own a point of its crop."""
    others = np.asarray(others, dtype=np.float64).reshape(-1, 2)
    others = others[np.hypot(*(others - np.asarray(centre)[:2]).T) < 2 * reach] if len(others) else others
    if not len(others) or not len(xyz):
        return xyz, height
    xy = xyz[:, :2].astype(np.float64)
    mine = ((xy - np.asarray(centre)[:2]) ** 2).sum(1) <= ((xy[:, None] - others[None]) ** 2).sum(2).min(1)
    return xyz[mine], height[mine]


def crop_height(cfg: RefinerConfig, box, ground_z: float) -> float | None:
    """The highest point (above the ground) a proposal's crop keeps: cfg.crop_top above the box's
    top, or None (no limit) when crop_top is unset."""
    if cfg.crop_top is None:
        return None
    return float(box[2] + box[5] / 2 - ground_z + cfg.crop_top)


# -------------------------------------------------------------------------------------- inference
def average_views(out: np.ndarray, turned: np.ndarray) -> np.ndarray:
    """One prediction from the network's outputs for a box's frame (`out`) and for the same frame
    turned by 180 degrees (`turned`: u, v negated, so its centre offset is negated; l, w, the
    yaw correction modulo 180 degrees, z and h read the same). (..., NUM_OUT) each."""
    mean = (out + turned) / 2
    mean[..., :2] = (out[..., :2] - turned[..., :2]) / 2
    return mean


@torch.no_grad()
def refine_with_net(net: BoxRefinerNet | PointwiseRefiner, cfg: RefinerConfig, boxes: np.ndarray, points: SortedPoints,
                    ground_z) -> np.ndarray:
    """Refined copies of `boxes` (K, 7) from the frame's body points (`SortedPoints`: xyz and
    heights above the ground); `ground_z(x, y)` gives the ground height under a box. Boxes with
    fewer than cfg.min_points points are returned unchanged. With cfg.views == 2 each box is also
    read in its frame turned by 180 degrees (the same box) and the two predictions are averaged
    (docs/detection.md: AP70 +9 to +24 points on the validation sequences)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    if len(boxes) == 0:
        return boxes.copy()
    inputs, which = [], []
    for k, box in enumerate(boxes):
        reach = 0.5 * math.hypot(box[3], box[4]) + cfg.crop_margin
        xyz, height = points.near(box[0], reach)
        if cfg.split_neighbours:
            xyz, height = own_points(xyz, height, box[:2], np.delete(boxes[:, :2], k, axis=0), reach)
        pts = proposal_frame_points(xyz, height, box, cfg.crop_margin,
                                    crop_height(cfg, box, float(ground_z(box[0], box[1]))))
        if len(pts) >= cfg.min_points:
            inputs.append(sample_points(pts, cfg.num_points))
            which.append(k)
    out = boxes.copy()
    if which:
        batch = np.stack(inputs)
        if cfg.views == 2:
            batch = np.concatenate([batch, batch * np.array([-1, -1, 1], np.float32)])
        pred = net.eval()(torch.from_numpy(batch)).double().numpy()
        if cfg.views == 2:
            pred = average_views(pred[:len(which)], pred[len(which):])
        for k, p in zip(which, pred):
            out[k] = apply_refinement(boxes[k], p, float(ground_z(boxes[k, 0], boxes[k, 1])), cfg.refine_height)
    return out


# --------------------------------------------------------------------------------------- training
def perturb_box(box, cfg: RefinerConfig, rng: np.random.Generator) -> np.ndarray:
    """A training proposal: the true box with detector-like errors."""
    p = np.array(box, dtype=np.float64)
    p[:2] += rng.normal(0.0, cfg.center_sigma, 2)
    p[6] += (rng.uniform(-np.pi / 2, np.pi / 2) if rng.random() < cfg.yaw_uniform
             else rng.normal(0.0, cfg.yaw_sigma))
    p[3:5] *= np.exp(rng.normal(0.0, cfg.size_sigma, 2))
    return p


def collect_persons(clouds_and_boxes, split_neighbours: bool = False) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """(xy relative to the box centre (n, 2), heights (n,), box, ground z under it) per labelled
    person, from (body xyz, body heights, boxes, ground plane) per frame: the points within
    REACH of each person (with `split_neighbours`, without those nearer another person's centre,
    as the refiner reads detections with `detect.refiner.split_neighbours`)."""
    persons = []
    for xyz, height, boxes, ground in clouds_and_boxes:
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
        for k, box in enumerate(boxes):
            near = (np.abs(xyz[:, 0] - box[0]) < REACH) & (np.abs(xyz[:, 1] - box[1]) < REACH)
            pts, hts = xyz[near], height[near]
            if split_neighbours:
                pts, hts = own_points(pts, hts, box[:2], np.delete(boxes[:, :2], k, axis=0), REACH)
            persons.append(((pts[:, :2] - box[:2]).astype(np.float32), hts.astype(np.float32),
                            box.copy(), float(ground.z_at(box[0], box[1]))))
    return persons


def training_batch(persons, indices, cfg: RefinerConfig, rng: np.random.Generator):
    """(inputs (B, N, 3), targets (B, NUM_OUT)) for the persons at `indices`, each rotated about its
    centre by a random angle, thinned by random dropout and given a perturbed proposal."""
    xs, ts = [], []
    for i in indices:
        rel, height, box, ground_z = persons[int(i)]
        angle = rng.uniform(-np.pi, np.pi)
        c, s = math.cos(angle), math.sin(angle)
        rot = np.empty((len(rel), 3), np.float64)
        rot[:, 0], rot[:, 1] = c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]
        rot[:, 2] = 0.0
        keep = rng.random(len(rel)) >= rng.uniform(0.0, cfg.point_dropout)
        truth = box.copy()
        truth[:2], truth[6] = 0.0, box[6] + angle               # person at the origin
        proposal = perturb_box(truth, cfg, rng)
        pts = proposal_frame_points(rot[keep], height[keep], proposal, cfg.crop_margin,
                                    crop_height(cfg, proposal, ground_z))
        if len(pts) == 0:
            pts = np.zeros((1, 3), np.float32)
        xs.append(sample_points(pts, cfg.num_points, rng))
        ts.append(refinement_target(truth, proposal, ground_z))
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ts))


def refiner_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return nn.functional.smooth_l1_loss(pred, target, beta=0.05)


def training_settings(settings: dict | None) -> dict | None:
    """The refiner settings that shape its training (resume compares these; `enabled`, `passes`
    and `views` only matter at inference)."""
    if settings is None:
        return None
    # keys added since a checkpoint was written read as their defaults (crop_top: None)
    settings = {**asdict(RefinerConfig()), **settings}
    return {k: v for k, v in settings.items() if k not in ("enabled", "passes", "views")}


def train_refiner(persons, cfg: RefinerConfig, seed: int, ckpt_dir: Path, *, save, load,
                  progress: bool = True) -> dict:
    """Train on `persons` (collect_persons); checkpoint after every epoch to
    ckpt_dir/refiner_last.pt (save/load: the detector's atomic writer and weights-only reader) and
    resume from it. Returns the final state dict."""
    if not persons:
        raise UserError("detect.refiner: the training frames hold no labelled person")
    net = build_refiner(cfg, seed)
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    steps = max(1, len(persons) // cfg.batch_size)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=cfg.lr, total_steps=cfg.epochs * steps)
    last, start = Path(ckpt_dir) / "refiner_last.pt", 0
    if last.exists():
        state = load(last)
        if training_settings(state.get("config")) != training_settings(asdict(cfg)):
            raise UserError(f"detect.refiner: checkpoint {last} was trained with other settings "
                             f"{state.get('config')}; delete it to start over")
        net.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        start = int(state["epoch"]) + 1
    for epoch in range(start, cfg.epochs):
        net.train()
        order = rng_for(seed, "refiner_shuffle", epoch).permutation(len(persons))
        bar = tqdm(range(steps), desc=f"refiner epoch {epoch + 1}/{cfg.epochs}", disable=not progress, leave=False)
        for step in bar:
            rng = rng_for(seed, "refiner_batch", epoch, step)
            x, t = training_batch(persons, order[step * cfg.batch_size:(step + 1) * cfg.batch_size], cfg, rng)
            loss = refiner_loss(net(x), t)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
        save({"model": net.state_dict(), "optimizer": optimizer.state_dict(),
              "scheduler": scheduler.state_dict(), "epoch": epoch, "config": asdict(cfg)}, last)
    return net.state_dict()


def refinement_check(net: BoxRefinerNet, persons, cfg: RefinerConfig, seed: int, n: int = 256) -> dict:
    """Mean 3D IoU with the truth of perturbed proposals of (up to n) persons before and after
    the network: the detector keeps the stage only when it helps (too few training persons can
    make it hurt)."""
    from .boxes import iou_matrix

    rng = rng_for(seed, "refiner_check")
    picks = rng.permutation(len(persons))[:n]
    before, after = [], []
    for i in picks:
        rel, height, box, ground_z = persons[int(i)]
        truth = box.copy()
        truth[:2] = 0.0
        proposal = perturb_box(truth, cfg, rng)
        xyz = np.zeros((len(rel), 3), np.float32)
        xyz[:, :2] = rel
        refined = refine_with_net(net, cfg, proposal[None], SortedPoints.of(xyz, height), lambda x, y: ground_z)[0]
        before.append(iou_matrix(proposal[None], truth[None], "3d")[0, 0])
        after.append(iou_matrix(refined[None], truth[None], "3d")[0, 0])
    return {"proposal_iou": round(float(np.mean(before)), 4), "refined_iou": round(float(np.mean(after)), 4),
            "persons": len(picks)}
