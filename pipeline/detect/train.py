"""Training PointPillars: centre-heatmap focal loss + L1 box regression, Adam, per-epoch atomic
checkpoints, resume after an interruption, seeded and deterministic.

Determinism: the model is initialised from `cfg.seed`; the frame order of epoch e and the
augmentation of frame i in epoch e come from `rng_for(seed, purpose, e, i)`, so a run resumed from
the checkpoint of epoch e-1 continues exactly as the uninterrupted run would have."""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from pipeline.checkpoints import save_checkpoint_file
from pipeline.threads import torch_threads
from sim.errors import UserError
from sim.rng import rng_for
from sim.typed_config import first_difference

from .augment import augment_frame, collect_person_bank
from .config import DetectorConfig
from .ground import estimate_ground, sanitize_points
from .pointpillars import (MODEL_SHAPE_KEYS, PointPillarsNet, build_model, grid_cell_size,
                           heatmap_shape, point_features, prepare_cloud)
from .refine_net import BoxRefinerNet, collect_persons, refinement_check, train_refiner

CHECKPOINT_DIR = "checkpoints"
FINAL_NAME = "pointpillars.pt"


# ----------------------------------------------------------------------------------------- data
def frame_arrays(frame, name: str = "frame"):
    """(points (N,3) float32, intensity (N,) float32, boxes (P,7) float64) from a frame object
    (attributes points / point_intensity / boxes, as sim.dataset.Frame) or a mapping."""
    get = frame.get if isinstance(frame, dict) else (lambda k, d=None: getattr(frame, k, d))
    points, boxes = get("points"), get("boxes")
    if points is None or boxes is None:
        raise UserError(f"{name}: a training frame needs 'points' and 'boxes'")
    intensity = get("point_intensity", get("intensity"))
    points, intensity = sanitize_points(points, intensity, name=f"{name}.points")
    if intensity is None:
        intensity = np.zeros(len(points), dtype=np.float32)
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.size and (boxes.ndim != 2 or boxes.shape[1] != 7):
        raise UserError(f"{name}.boxes: expected (P, 7), got shape {boxes.shape}")
    return points, intensity, boxes.reshape(-1, 7)


def _is_dataset(obj) -> bool:
    return hasattr(obj, "frame") and hasattr(obj, "__len__")


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()          # the caller's own array stays writeable
    view.flags.writeable = False
    return view


class FrameSource:
    """Random access over a SimDataset-like object (len + frame(i, labels=True)), a list of them
    (concatenated in order: training on several simulated sequences), a sequence of frames, or a
    one-shot iterable (materialised once, since every epoch must see the same frames).

    `arrays(i)` keeps the decoded arrays of the frames it has read, up to `cache_bytes` in all
    (later frames are read again on each visit): the epochs visit the frames in shuffled order,
    so a shard-level cache reads a whole Parquet shard for almost every frame (measured: 40% of an
    epoch on the study's 300 frames, ~0.9 MB each). The cached arrays are read-only."""

    def __init__(self, frames, cache_bytes: int = 2 << 30):
        self._cache: dict[int, tuple] = {}
        self._cache_bytes, self._cached_bytes = int(cache_bytes), 0
        if isinstance(frames, (list, tuple)) and frames and all(_is_dataset(d) for d in frames):
            starts = np.cumsum([0] + [len(d) for d in frames])

            def get(i):
                k = int(np.searchsorted(starts, i, side="right")) - 1
                return frames[k].frame(int(i - starts[k]), labels=True)
            self._get, self._len = get, int(starts[-1])
        elif _is_dataset(frames):
            self._get = lambda i: frames.frame(i, labels=True)
            self._len = len(frames)
        elif hasattr(frames, "__getitem__") and hasattr(frames, "__len__"):
            self._get = frames.__getitem__
            self._len = len(frames)
        else:
            items = list(frames)
            self._get = items.__getitem__
            self._len = len(items)
        if self._len == 0:
            raise UserError("frames: the training set is empty")

    def __len__(self):
        return self._len

    def arrays(self, i: int):
        i = int(i)
        if i in self._cache:
            return self._cache[i]
        out = frame_arrays(self._get(i), name=f"frame {i}")
        size = sum(a.nbytes for a in out)
        if self._cached_bytes + size <= self._cache_bytes:
            out = tuple(_read_only(a) for a in out)
            self._cache[i] = out
            self._cached_bytes += size
        return out

    def spread(self, n: int) -> list[int]:
        """Up to n frame indices evenly spread over the whole source (every sequence of a
        concatenated one), first and last included."""
        return [int(i) for i in np.unique(np.linspace(0, self._len - 1, min(self._len, n)).round())]


# -------------------------------------------------------------------------------------- targets
def build_targets(boxes_per_frame, grounds, cfg: DetectorConfig):
    """Gaussian centre heatmaps (B, 1, H, W) and, at each person's centre cell, the regression
    targets (B, 8, H, W) with a mask (B, H, W)."""
    height, width = heatmap_shape(cfg)
    cell = grid_cell_size(cfg)
    batch = len(boxes_per_frame)
    heat = np.zeros((batch, 1, height, width), dtype=np.float32)
    reg = np.zeros((batch, 8, height, width), dtype=np.float32)
    mask = np.zeros((batch, height, width), dtype=bool)
    ys, xs = np.mgrid[0:height, 0:width]
    sigma = cfg.heatmap_sigma
    for b, (boxes, ground) in enumerate(zip(boxes_per_frame, grounds)):
        for box in boxes:
            u = (box[0] - cfg.x_range[0]) / cell
            v = (box[1] - cfg.y_range[0]) / cell
            ix, iy = int(math.floor(u)), int(math.floor(v))
            if not (0 <= ix < width and 0 <= iy < height):
                continue
            g = np.exp(-((xs - ix) ** 2 + (ys - iy) ** 2) / (2 * sigma ** 2)).astype(np.float32)
            heat[b, 0] = np.maximum(heat[b, 0], g)
            reg[b, :, iy, ix] = [u - ix, v - iy, box[2] - ground.z_at(box[0], box[1]),
                                 math.log(max(box[3], 1e-3)), math.log(max(box[4], 1e-3)),
                                 math.log(max(box[5], 1e-3)), math.sin(2 * box[6]), math.cos(2 * box[6])]
            mask[b, iy, ix] = True
    return torch.from_numpy(heat), torch.from_numpy(reg), torch.from_numpy(mask)


def detection_loss(heat_logits, reg_pred, heat_target, reg_target, mask):
    """CenterNet focal loss (alpha 2, beta 4) normalised by the number of people + L1 regression."""
    prob = torch.sigmoid(heat_logits).clamp(1e-4, 1 - 1e-4)
    pos = heat_target >= 1.0 - 1e-6
    pos_loss = -(torch.log(prob) * (1 - prob) ** 2)[pos].sum()
    neg_loss = -(torch.log(1 - prob) * prob ** 2 * (1 - heat_target) ** 4)[~pos].sum()
    num_pos = max(int(pos.sum()), 1)
    heat_loss = (pos_loss + neg_loss) / num_pos
    if mask.any():
        pred = reg_pred.permute(0, 2, 3, 1)[mask]
        target = reg_target.permute(0, 2, 3, 1)[mask]
        reg_loss = F.l1_loss(pred, target, reduction="sum") / num_pos
    else:
        reg_loss = reg_pred.sum() * 0.0
    return heat_loss + reg_loss, {"heatmap": float(heat_loss.detach()), "regression": float(reg_loss.detach())}


# ---------------------------------------------------------------------------------- checkpoints
def save_atomic(obj: dict[str, Any], path: Path) -> None:
    """Write to a temporary file in the same folder, then os.replace: a crash never leaves a
    half-written checkpoint under the real name."""
    save_checkpoint_file(obj, path)


# What a resumed run must share with the run that wrote last.pt: the network's shape and every
# setting of its training (epochs: the one-cycle schedule spans the run; num_threads: results
# differ between thread counts; the grid range places the training targets).
TRAINING_KEYS = ("seed", "batch_size", "lr", "epochs", "weight_decay", "heatmap_sigma", "num_threads",
                 "x_range", "y_range", "aug_rotation", "aug_flip", "aug_scale", "aug_point_dropout",
                 "aug_copy_paste")


def _check_resumable(state, cfg: DetectorConfig, path: Path, num_frames: int):
    saved, now = state.get("config", {}), cfg.to_dict()
    keys = MODEL_SHAPE_KEYS + TRAINING_KEYS
    # a key an older checkpoint lacks: not checked
    found = first_difference({k: saved.get(k, now[k]) for k in keys}, {k: now[k] for k in keys})
    if found:
        key, old, new = found
        raise UserError(f"{key}: checkpoint {path} was trained with {old!r}, config says {new!r}; "
                        f"use another out_dir or delete the checkpoints to start over")
    if state.get("frames", num_frames) != num_frames:
        raise UserError(f"frames: checkpoint {path} was trained on {state['frames']} frames, this run has "
                        f"{num_frames}; use another out_dir or delete the checkpoints to start over")


# ------------------------------------------------------------------------------------- training
def train_detector(frames, cfg: DetectorConfig, out_dir, *, resume: bool = True,
                   progress: bool = True, device: str = "cpu",
                   after_step: Callable[[int, int], None] | None = None, refiner_frames=None) -> Path:
    """Train on `frames` (SimDataset-like, sequence or iterable of frames with points, boxes and
    optionally point_intensity) for cfg.epochs epochs; returns the path of the final weights
    `out_dir/pointpillars.pt`. Checkpoints: `out_dir/checkpoints/epoch_XXX.pt` and `last.pt`.
    With `resume`, training continues after the last completed epoch found there.
    `after_step(epoch, step)` is called after every optimiser step (used to test interruptions).
    Runs with cfg.num_threads torch threads (0: the caller's count), restored afterwards.
    `refiner_frames` (same kinds as `frames`; None: `frames`): the frames the box refiner trains and
    is checked on, e.g. more sequences than PointPillars sees (the refiner is cheap to train)."""
    cfg = cfg.validate()
    with torch_threads(cfg.num_threads):
        return _train_detector(frames, cfg, out_dir, resume=resume, progress=progress, device=device,
                               after_step=after_step, refiner_frames=refiner_frames)


def _train_detector(frames, cfg: DetectorConfig, out_dir, *, resume: bool, progress: bool, device: str,
                    after_step: Callable[[int, int], None] | None, refiner_frames=None) -> Path:
    out_dir = Path(out_dir)
    ckpt_dir = out_dir / CHECKPOINT_DIR
    source = FrameSource(frames)
    refiner_source = source if refiner_frames is None else FrameSource(refiner_frames)
    model: PointPillarsNet = build_model(cfg).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = math.ceil(len(source) / cfg.batch_size)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=cfg.lr,
                                                    total_steps=cfg.epochs * steps_per_epoch,
                                                    pct_start=0.2)
    history: list[dict[str, float]] = []
    start_epoch = 0
    last = ckpt_dir / "last.pt"
    if resume and last.exists():
        from pipeline.checkpoints import load_checkpoint_file

        # a damaged last.pt (atomic writes make it rare: a copied or hand-edited folder) is named
        state = load_checkpoint_file(last, "detector training", map_location=device,
                                     required=("model", "optimizer", "scheduler", "epoch", "config", "history"))
        _check_resumable(state, cfg, last, len(source))
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        history = list(state["history"])
        start_epoch = int(state["epoch"]) + 1

    # bank of person crops for copy-paste from 32 frames spread over the whole source (all the
    # sequences of a concatenated one); fixed, so resumes see the same bank
    grounds: dict[int, Any] = {}

    def ground_of(i: int, points):   # frame i's points are the same every epoch: so is its plane
        if i not in grounds:
            grounds[i] = estimate_ground(points, seed=cfg.seed)
        return grounds[i]

    bank = []
    if cfg.aug_copy_paste > 0:
        spread = [int(i) for i in source.spread(32)]
        bank_frames = [source.arrays(i) for i in spread]
        bank = collect_person_bank(bank_frames, [ground_of(i, f[0]) for i, f in zip(spread, bank_frames)])

    for epoch in range(start_epoch, cfg.epochs):
        model.train()
        order = rng_for(cfg.seed, "detect_shuffle", epoch).permutation(len(source))
        totals = {"loss": 0.0, "heatmap": 0.0, "regression": 0.0}
        bar = tqdm(range(steps_per_epoch), desc=f"detect epoch {epoch + 1}/{cfg.epochs}",
                   disable=not progress, leave=False)
        for step in bar:
            clouds, boxes_list = [], []
            for i in order[step * cfg.batch_size:(step + 1) * cfg.batch_size]:
                points, intensity, boxes = source.arrays(int(i))
                rng = rng_for(cfg.seed, "detect_augment", epoch, int(i))
                ground = ground_of(int(i), points)
                points, intensity, boxes = augment_frame(points, intensity, boxes, ground, cfg, rng, bank)
                cloud = prepare_cloud(points, intensity, cfg)
                if len(cloud.xyz) == 0:
                    continue
                clouds.append(cloud)
                boxes_list.append(boxes)
            if not clouds:
                continue
            heat_logits, reg_pred = model(point_features(clouds, cfg, device), len(clouds))
            heat_t, reg_t, mask = build_targets(boxes_list, [c.ground for c in clouds], cfg)
            loss, parts = detection_loss(heat_logits, reg_pred, heat_t.to(device), reg_t.to(device),
                                         mask.to(device))
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            totals["loss"] += float(loss.detach())
            totals["heatmap"] += parts["heatmap"]
            totals["regression"] += parts["regression"]
            bar.set_postfix(loss=f"{float(loss.detach()):.3f}")
            if after_step is not None:
                after_step(epoch, step)
        history.append({k: v / steps_per_epoch for k, v in totals.items()} | {"epoch": float(epoch)})
        state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                 "scheduler": scheduler.state_dict(), "epoch": epoch, "config": cfg.to_dict(),
                 "history": history, "frames": len(source)}
        save_atomic(state, ckpt_dir / f"epoch_{epoch:03d}.pt")
        save_atomic(state, last)
    final_state = {"model": model.state_dict(), "config": cfg.to_dict(), "history": history}
    if cfg.refiner.enabled:    # the second stage, on every labelled person of the training frames
        persons = collect_persons((_body_points(refiner_source.arrays(i), cfg) for i in range(len(refiner_source))),
                                  split_neighbours=cfg.refiner.split_neighbours)
        weights = train_refiner(persons, cfg.refiner, cfg.seed, ckpt_dir, save=save_atomic,
                                load=lambda p: torch.load(p, map_location="cpu", weights_only=True),
                                progress=progress)
        net = BoxRefinerNet(cfg.refiner)
        net.load_state_dict(weights)
        check = refinement_check(net, persons, cfg.refiner, cfg.seed)
        check.update(_detector_check(model, net, refiner_source, cfg))
        final_state["refiner_check"] = check
        # kept only when it helps both perturbed training boxes and the detector's own boxes on
        # the training frames (AP70 up, AP50 not down by more than a point): too few persons, or
        # people crowded closer than the training crops show, can make it hurt
        helps = (check["refined_iou"] > check["proposal_iou"] and check["ap70_with"] > check["ap70_without"]
                 and check["ap50_with"] >= check["ap50_without"] - 1.0)
        if helps:
            final_state["refiner"] = weights
        else:
            warnings.warn(f"detect.refiner: not kept, it does not improve the training boxes (3D IoU of "
                          f"perturbed boxes {check['proposal_iou']} -> {check['refined_iou']}, detector AP50 "
                          f"{check['ap50_without']} -> {check['ap50_with']}, AP70 {check['ap70_without']} -> "
                          f"{check['ap70_with']} on {check['frames']} training frames)", RuntimeWarning,
                          stacklevel=2)
    final = out_dir / FINAL_NAME
    save_atomic(final_state, final)
    return final


def _detector_check(model: PointPillarsNet, refiner: BoxRefinerNet, source: FrameSource,
                    cfg: DetectorConfig, max_frames: int = 32) -> dict:
    """AP50 / AP70 3D (%) of the detector without and with the refiner on up to `max_frames`
    training frames spread over the source (all detections down to score 0.05, as in evaluation)."""
    from .evaluate import evaluate_detections
    from .pointpillars import PointPillarsDetector

    low = DetectorConfig.from_dict({**cfg.to_dict(), "score_threshold": 0.05})
    model.eval()
    without = PointPillarsDetector(model, low)
    with_net = PointPillarsDetector(model, low, refiner=refiner)
    picks = source.spread(max_frames)
    found = {"without": [], "with": []}
    truth = []
    for i in picks:
        points, intensity, boxes = source.arrays(i)
        truth.append(boxes)
        for key, det in (("without", without), ("with", with_net)):
            d = det(points, intensity)
            found[key].append((d.boxes, d.scores))
    out = {"frames": len(picks)}
    for key, dets in found.items():
        aps = evaluate_detections(dets, truth)
        out[f"ap50_{key}"] = round(aps["AP50_3d"].ap, 2)
        out[f"ap70_{key}"] = round(aps["AP70_3d"].ap, 2)
    return out


def _body_points(arrays, cfg: DetectorConfig):
    """(body xyz, heights above ground, boxes) of one training frame, prepared as at inference."""
    points, intensity, boxes = arrays
    cloud = prepare_cloud(points, intensity, cfg)
    body = cloud.height >= cfg.ground_cut
    return cloud.xyz[body], cloud.height[body], boxes, cloud.ground
