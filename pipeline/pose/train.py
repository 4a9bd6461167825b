"""Supervised training of the volumetric pose network on per-person samples.

L1 loss on the 15 joint positions (metres; missing labels masked), Adam (paper: lr 1e-3, batch 8),
on-the-fly augmentation, one checkpoint per epoch written atomically (tmp file + os.replace) and
resumed automatically, seeded end to end (the augmentation of sample i in epoch e is drawn from
rng_for(seed, "pose_aug", e, i), so a resumed run reproduces an uninterrupted one exactly), tqdm
progress, and torch DDP when started under torchrun (pipeline.pose.ddp, the entry point) or by
`train(..., rank, world_size)` with an initialised process group. Checkpoints load with
torch.load(weights_only=True).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Dataset

from pipeline.checkpoints import save_checkpoint_file
from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.nets import PoseModelConfig, input_channels
from pipeline.pose.orient import facing_groups, facing_source, reference_rotation
from pipeline.pose.samples import PersonSample, encode_batch, rotate_sample_z  # noqa: F401 (re-export)
from pipeline.pose.volume import CubeConfig
from sim.geometry import rotation_z
from sim.errors import UserError, one_line
from sim.rng import rng_for
from sim.typed_config import first_difference


@dataclass
class AugmentConfig:
    enabled: bool = True
    center_jitter: float = 0.05    # m, std of the cube-centre shift (detector/box imprecision)
    rotate_z: float = 180.0        # deg, rotation about the vertical axis through the cube centre
    point_dropout: float = 0.3     # max fraction of points dropped
    point_noise: float = 0.01      # m, std of Gaussian point noise
    det_noise_px: float = 2.0      # px, std of 2D keypoint noise (full resolution)
    keypoint_drop: float = 0.05    # probability a 2D keypoint is missed
    view_drop: float = 0.15        # probability a view has no detection (at least one kept)
    no_camera: float = 0.05        # probability a sample has no 2D detection at all (LiDAR only)
    no_lidar: float = 0.05         # probability a sample has no points (camera only)

    def __post_init__(self):
        self.validate()

    def validate(self):
        for k in ("center_jitter", "rotate_z", "point_noise", "det_noise_px"):
            if getattr(self, k) < 0:
                raise ValueError(f"{k}: must be >= 0, got {getattr(self, k)}")
        for k in ("point_dropout", "keypoint_drop", "view_drop", "no_camera", "no_lidar"):
            if not 0 <= getattr(self, k) <= 1:
                raise ValueError(f"{k}: must be in [0, 1], got {getattr(self, k)}")
        if self.no_camera + self.no_lidar > 1:
            raise ValueError("no_camera + no_lidar: must be <= 1 (a sample never loses both)")


class ScheduleSettings:
    """The optimisation settings that supervised training (TrainConfig) and adaptation
    (pipeline.adapt.loop.AdaptConfig) share, checked and scheduled once: a mixin over dataclasses
    with epochs, batch_size, lr, lr_schedule and lr_min_factor (it adds no fields, so their key
    order, and every config written from them, stays as it was)."""

    def validate_schedule(self):
        if self.epochs < 1:
            raise ValueError(f"epochs: must be >= 1, got {self.epochs}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size: must be >= 1, got {self.batch_size}")
        if not self.lr > 0:
            raise ValueError(f"lr: must be > 0, got {self.lr}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule: must be one of {list(LR_SCHEDULES)}, got {self.lr_schedule!r}")
        if not 0 <= self.lr_min_factor <= 1:
            raise ValueError(f"lr_min_factor: must be in [0, 1], got {self.lr_min_factor}")

    def lr_at(self, progress: float) -> float:
        return scheduled_lr(self.lr, self.lr_schedule, self.lr_min_factor, progress)


@dataclass
class TrainConfig(ScheduleSettings):
    epochs: int = 4
    batch_size: int = 8
    lr: float = 1e-3
    seed: int = 0
    num_workers: int = 0           # DataLoader workers (input encoding is the CPU-heavy part)
    progress: bool = True
    lr_schedule: str = "cosine"    # constant | cosine (per step, from lr down to lr * lr_min_factor)
    lr_min_factor: float = 0.05

    def __post_init__(self):
        self.validate()

    def validate(self):
        self.validate_schedule()
        if self.num_workers < 0:
            raise ValueError(f"num_workers: must be >= 0, got {self.num_workers}")


LR_SCHEDULES = ("constant", "cosine")


def scheduled_lr(lr: float, schedule: str, min_factor: float, progress: float) -> float:
    """Learning rate at `progress` in [0, 1] of the whole run (a function of the step only, so
    a resumed run follows the same schedule): constant, or cosine from lr down to lr * min_factor.
    Shared by supervised training (TrainConfig) and adaptation (pipeline.adapt.loop.AdaptConfig)."""
    if schedule == "constant":
        return lr
    low = lr * min_factor
    return low + (lr - low) * 0.5 * (1 + math.cos(math.pi * min(max(progress, 0.0), 1.0)))


# --- augmentation -------------------------------------------------------------------------------
def augment(sample: PersonSample, cfg: AugmentConfig, rng: np.random.Generator,
            cube: CubeConfig | None = None, facing_source: str = "detections") -> PersonSample:
    """One random training view of a sample (see AugmentConfig). With `cube.orient: facing` the
    rotation is drawn around the person's facing, estimated from what the network will see (the
    augmented 2D detections, or with facing_source "points" the augmented points;
    pipeline.pose.orient), within +-cube.orient_jitter."""
    if not cfg.enabled:
        return sample
    draw = rng.uniform(-cfg.rotate_z, cfg.rotate_z)
    facing = cube is not None and cube.orient == "facing"
    angle = np.radians(draw)
    s = sample if facing else rotate_sample_z(sample, angle)
    if not facing:
        # the world change, so a loss can map labels of the original world into this one
        s.meta["world_rotation"] = rotation_z(angle)
        s.meta["world_pivot"] = np.asarray(sample.center, np.float64).reshape(3)
    pts = np.asarray(s.points, dtype=np.float64).reshape(-1, 3)
    if len(pts):
        keep = rng.uniform(size=len(pts)) >= rng.uniform(0, cfg.point_dropout)
        pts = pts[keep] + rng.normal(0, cfg.point_noise, (int(keep.sum()), 3))
    # a whole missing modality happens at inference (a person hidden from every LiDAR, or with no
    # 2D detection), so the fused model sees it in training too; never both at once
    modality_draw = rng.uniform()
    if modality_draw < cfg.no_lidar:
        pts = pts[:0]
    det = np.array(s.det2d, dtype=np.float64, copy=True)
    det[..., :2] += rng.normal(0, cfg.det_noise_px, det[..., :2].shape)
    miss = rng.uniform(size=det.shape[:2]) < cfg.keypoint_drop
    drop_view = rng.uniform(size=det.shape[0]) < cfg.view_drop
    if drop_view.all():
        drop_view[rng.integers(det.shape[0])] = False
    if cfg.no_lidar <= modality_draw < cfg.no_lidar + cfg.no_camera:
        drop_view[:] = True
    miss |= drop_view[:, None]
    det[miss] = [np.nan, np.nan, 0.0]
    center = np.asarray(s.center) + rng.normal(0, cfg.center_jitter, 3)
    out = PersonSample(points=pts, center=center, cameras=s.cameras, det2d=det, joints15=s.joints15,
                       person_id=s.person_id, frame_index=s.frame_index, meta=dict(s.meta))
    if facing:
        # the same draw, as a turn within the jitter around the facing (full circle if unknown);
        # rotated last, about the unjittered centre, so the facing is read from the final 2D
        ref = reference_rotation(out, cube, facing_source)
        if ref is not None:
            angle = ref[0] + ref[1] * (draw / cfg.rotate_z if cfg.rotate_z > 0 else 0.0)
        out = rotate_sample_z(out, angle, pivot=sample.center)
        out.meta["world_rotation"] = rotation_z(angle)
        out.meta["world_pivot"] = np.asarray(sample.center, np.float64).reshape(3)
    return out


class AugmentedSamples(Dataset):
    """Item i: (i, sample i augmented by the draw of (seed, epoch, i)); `set_epoch` selects the
    draw, so every (epoch, index) pair is reproducible. Augmentation works on the small per-sample
    arrays (points, 2D detections, re-posed cameras); the expensive encoding runs once per batch
    in torch (`BatchEncoder`)."""

    def __init__(self, samples: Sequence[PersonSample], aug: AugmentConfig | None = None, seed: int = 0,
                 cube: CubeConfig | None = None, facing_source: str = "detections"):
        self.samples, self.aug, self.seed, self.cube = samples, aug, seed, cube
        self.facing_source = facing_source
        self.epoch = 0

    def set_epoch(self, epoch: int):
        self.epoch = int(epoch)

    def __len__(self):
        return len(self.samples)

    def __getitem__(self, i):
        s = self.samples[i]
        if self.aug is not None:
            s = augment(s, self.aug, rng_for(self.seed, "pose_aug", self.epoch, i), self.cube,
                        self.facing_source)
        return int(i), s


class BatchEncoder:
    """DataLoader collate_fn: a list of (sample id, PersonSample) -> `encode_batch`'s dict."""

    def __init__(self, cube: CubeConfig, lidar: bool, camera: bool, num_joints: int = 15):
        self.cube, self.lidar, self.camera, self.num_joints = cube, lidar, camera, num_joints

    def __call__(self, items):
        ids = [i for i, _ in items]
        return encode_batch([s for _, s in items], self.cube, lidar=self.lidar, camera=self.camera,
                            num_joints=self.num_joints, sample_ids=ids)


def l1_joint_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error over finite target coordinates (missing joints masked)."""
    ok = torch.isfinite(target)
    diff = (pred - torch.nan_to_num(target)).abs() * ok
    return diff.sum() / ok.sum().clamp(min=1)


def supervised_l1(batch: dict, output: dict) -> tuple[torch.Tensor, dict]:
    """The default training loss: L1 to the ground-truth joints (metres; missing labels masked)."""
    loss = l1_joint_loss(output["joints"], batch["target"])
    return loss, {"l1": loss.detach()}


def batch_to(batch: dict, device) -> dict:
    """The batch with every tensor (and the CameraTensors) on `device`."""
    out = {}
    for k, v in batch.items():
        out[k] = v.to(device) if hasattr(v, "to") else v
    return out


# --- checkpoints --------------------------------------------------------------------------------
def save_checkpoint(path, estimator: PoseEstimator, optimizer, epoch: int, history: list[float],
                    logs: list[dict] | None = None, training: dict | None = None):
    """`training`: the run's `training_fingerprint` (what a resumed run must share with it)."""
    # atomic: a crash leaves the previous checkpoint intact
    save_checkpoint_file({"model": estimator.state_dict(), "optimizer": optimizer.state_dict() if optimizer else {},
                          "epoch": int(epoch), "history": [float(h) for h in history],
                          "logs": [{str(k): float(v) for k, v in d.items()} for d in (logs or [])],
                          "model_cfg": asdict(estimator.model_cfg), "cube_cfg": asdict(estimator.cube_cfg),
                          **({"training": training} if training is not None else {})}, path)


def samples_digest(samples: Sequence[PersonSample]) -> str:
    """sha256 of what training reads of each sample (points, cube centre, 2D detections, labels,
    camera calibrations), in order: another split, crop or subset gives another digest."""
    import hashlib

    h = hashlib.sha256()
    for s in samples:
        for arr in (s.points, s.center, s.det2d, s.joints15 if s.joints15 is not None else np.empty(0)):
            arr = np.ascontiguousarray(arr, dtype=np.float64)
            h.update(str(arr.shape).encode())
            h.update(arr.tobytes())
        for cam in s.cameras:
            for arr in (cam.K, cam.R, cam.t, cam.dist):
                h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
            h.update(f"{cam.width}x{cam.height}".encode())
    return h.hexdigest()


def training_fingerprint(train_cfg: "TrainConfig", aug_cfg: "AugmentConfig", samples, world_size: int,
                         loss_fn) -> dict:
    """What a run resumed from a checkpoint must share with the run that wrote it: the training
    and augmentation settings (less progress bars and DataLoader workers, which change nothing;
    less epochs under a constant learning rate, where a finished run may be trained further), the
    training samples (samples_digest), the number of DDP ranks (each rank's shard) and the loss."""
    train = asdict(train_cfg)
    for key in ("progress", "num_workers") + (("epochs",) if train_cfg.lr_schedule == "constant" else ()):
        train.pop(key)
    return {"train": train, "augment": asdict(aug_cfg), "samples": len(samples),
            "samples_sha256": samples_digest(samples), "world_size": int(world_size),
            "loss": loss_name(loss_fn)}


def loss_name(loss_fn) -> str:
    """A loss function's module and name, and for a functools.partial its arguments too (two
    partials of one function with other weights are other losses). Lambdas and closures are told
    apart by name only: give a loss a name to have it checked on resume."""
    import functools

    if isinstance(loss_fn, functools.partial):
        return f"{loss_name(loss_fn.func)}(*{loss_fn.args!r}, **{sorted(loss_fn.keywords.items())!r})"
    name = getattr(loss_fn, "__qualname__", type(loss_fn).__qualname__)
    return f"{getattr(loss_fn, '__module__', type(loss_fn).__module__)}.{name}"


def _check_resumable(path, saved: dict | None, expected: dict):
    """A one-line UserError naming the first training setting where the checkpoint at `path`
    differs from this run (a resumed run would mix two trainings, the result of neither). A
    checkpoint written before fingerprints existed is resumed with a warning."""
    if saved is None:
        import warnings

        warnings.warn(f"{path}: checkpoint does not record its training settings (written by an older "
                      "version); resumed without checking them", RuntimeWarning, stacklevel=3)
        return
    found = first_difference({s: saved.get(s, {}) for s in ("train", "augment")},
                             {s: expected[s] for s in ("train", "augment")})
    if found:
        key, old, new = found
        raise UserError(f"{path}: checkpoint was trained with {key} = {old!r}, this run has {new!r}; delete it "
                        "or use a different output path")
    what = {"samples": "training samples", "samples_sha256": "training samples (same count, other content)",
            "world_size": "DDP ranks", "loss": "loss"}
    for key, name in what.items():
        if saved.get(key) != expected[key]:
            detail = "" if key == "samples_sha256" else f" ({saved.get(key)!r}, this run {expected[key]!r})"
            raise UserError(f"{path}: checkpoint was trained on other {name}{detail}; delete it or use a "
                            "different output path")


CHECKPOINT_KEYS = ("model", "model_cfg", "cube_cfg")


def load_checkpoint(path) -> dict:
    """The dict of a pose checkpoint; a missing, empty, truncated or foreign file (e.g. a detector
    checkpoint) is a one-line UserError naming it."""
    from pipeline.checkpoints import load_checkpoint_file

    ck = load_checkpoint_file(path, "pose", required=CHECKPOINT_KEYS)
    for key in ("model_cfg", "cube_cfg"):
        if not isinstance(ck[key], dict):
            raise UserError(f"{path}: not a pose checkpoint ('{key}' is not a mapping)")
    return ck


def _config_mismatch(path, saved: dict, expected, section: str):
    """A UserError naming the first setting where the checkpoint differs from `expected`. A key
    the checkpoint lacks (written before the setting existed) counts as that setting's default,
    which is what the checkpoint was trained with."""
    found = first_difference({**asdict(type(expected)()), **saved}, asdict(expected), f"{section}.")
    if found:
        key, old, new = found
        return UserError(f"{path}: checkpoint has {key} = {old!r}, the config says {new!r} (another grid or "
                         "variant; retrain or point to the right file)")
    return None


def load_estimator(path, device="cpu", model_cfg: PoseModelConfig | None = None,
                   cube_cfg: CubeConfig | None = None) -> PoseEstimator:
    """A trained PoseEstimator in eval mode from a checkpoint written by `train`. With `model_cfg`
    / `cube_cfg` the checkpoint must have been trained with exactly these settings (a checkpoint
    of another grid or variant is refused, not silently evaluated)."""
    ck = load_checkpoint(path)
    for saved, expected, section in ((ck["model_cfg"], model_cfg, "model"), (ck["cube_cfg"], cube_cfg, "cube")):
        if expected is not None and (err := _config_mismatch(path, saved, expected, section)):
            raise err
    try:
        est = PoseEstimator(PoseModelConfig(**ck["model_cfg"]), CubeConfig(**ck["cube_cfg"]))
        est.load_state_dict(ck["model"])
    except (TypeError, ValueError, RuntimeError) as err:
        raise UserError(f"{path}: the saved weights or settings do not load ({one_line(err)[:200]})") from None
    return est.to(device).eval()


# --- training loop ------------------------------------------------------------------------------
def train(samples: Sequence[PersonSample], out_path, model_cfg: PoseModelConfig | None = None,
          cube_cfg: CubeConfig | None = None, train_cfg: TrainConfig | None = None,
          aug_cfg: AugmentConfig | None = None, rank: int = 0, world_size: int = 1,
          device: str | torch.device = "cpu", init=None, loss_fn=None) -> list[float]:
    """Train (or resume) and return the mean training loss per epoch; see `fit`."""
    return fit(samples, out_path, model_cfg, cube_cfg, train_cfg, aug_cfg, rank, world_size, device,
               init=init, loss_fn=loss_fn)[1]


def fit(samples: Sequence[PersonSample], out_path, model_cfg: PoseModelConfig | None = None,
        cube_cfg: CubeConfig | None = None, train_cfg: TrainConfig | None = None,
        aug_cfg: AugmentConfig | None = None, rank: int = 0, world_size: int = 1,
        device: str | torch.device = "cpu", init=None, loss_fn=None, on_epoch_end=None
        ) -> tuple[PoseEstimator, list[float]]:
    """Train (or resume training of) a PoseEstimator on `samples`, writing `out_path` after every
    epoch. Under DDP (world_size > 1, process group initialised by the caller) every rank trains on
    its shard of each epoch's shuffled order; only rank 0 writes. `init`: a checkpoint whose
    weights start the run (fine-tuning; see fit_many); `loss_fn(batch, output) -> (loss, logs)`
    replaces the supervised L1. Returns the estimator (this rank's copy) and the mean loss per
    epoch."""
    model_cfg = model_cfg or PoseModelConfig()
    out = fit_many(samples, {"model": (model_cfg, out_path)}, cube_cfg, train_cfg, aug_cfg, rank,
                   world_size, device, on_epoch_end=on_epoch_end,
                   init=None if init is None else {"model": init}, loss_fn=loss_fn)
    return out["model"]


def fit_many(samples: Sequence[PersonSample], models: dict[str, tuple[PoseModelConfig, str | Path]],
             cube_cfg: CubeConfig | None = None, train_cfg: TrainConfig | None = None,
             aug_cfg: AugmentConfig | None = None, rank: int = 0, world_size: int = 1,
             device: str | torch.device = "cpu", on_epoch_end=None, init: dict | None = None,
             loss_fn=None) -> dict[str, tuple[PoseEstimator, list[float]]]:
    """Train several models (e.g. the fused, LiDAR-only and camera-only variants) in lockstep on
    the same augmented batches, so each batch is encoded once for all of them. Every model gets
    exactly the weights it would get trained alone by `fit` (same seed, same batches; a model
    ignores the inputs of the modality it does not use), its own optimizer and its own
    checkpoint; resuming continues each model from its own last epoch. `on_epoch_end(epoch,
    {name: estimator})`, if given, is called on rank 0 after each epoch's checkpoints are written
    (e.g. for a validation curve, or to refresh pseudo-labels).

    The open loop: `init` {name: checkpoint path} starts a model from those weights (a fresh
    optimizer, epoch 0) when its output checkpoint does not exist yet (an existing output is
    resumed as always); a checkpoint of another grid or variant is refused with one line naming
    the file. `loss_fn(batch, output) -> (loss, logs)` (default `supervised_l1`) sees the batch of
    `encode_batch` (inputs, target, cameras, det2d, sample_id, ...; sample_id indexes `samples`)
    and output {"joints": (B, K, 3), "entropy": (B, K)} (soft-argmax joints in the batch's
    augmented world, per-joint entropy H = -sum q ln q of the normalised volume, nats); `logs`
    maps names to scalars, averaged per epoch and stored in the checkpoint ("logs")."""
    loss_fn = loss_fn or supervised_l1
    init = dict(init or {})
    unknown = sorted(set(init) - set(models))
    if unknown:
        raise ValueError(f"init: no model named {unknown} (models: {sorted(models)})")
    cube_cfg = cube_cfg or CubeConfig()
    train_cfg, aug_cfg = train_cfg or TrainConfig(), aug_cfg if aug_cfg is not None else AugmentConfig()
    if len(samples) == 0:
        raise UserError("samples: the training set is empty")
    if not models:
        raise ValueError("models: nothing to train")
    uses_camera = {k: bool(input_channels(v[0].modality, v[0].num_joints)[1]) for k, v in models.items()}
    groups = facing_groups(cube_cfg, uses_camera)
    if len(groups) > 1:
        # models whose facings come from different inputs see other views: their own batches
        kw = dict(cube_cfg=cube_cfg, train_cfg=train_cfg, aug_cfg=aug_cfg, rank=rank, world_size=world_size,
                  device=device, on_epoch_end=on_epoch_end, loss_fn=loss_fn)
        out = {}
        for group in groups:
            out.update(fit_many(samples, {k: models[k] for k in group},
                                init={k: v for k, v in init.items() if k in group}, **kw))
        return {k: out[k] for k in models}
    fingerprint = training_fingerprint(train_cfg, aug_cfg, samples, world_size, loss_fn)
    state = {}
    for key, (model_cfg, out_path) in models.items():
        out_path = Path(out_path)
        torch.manual_seed(train_cfg.seed)
        est = PoseEstimator(model_cfg, cube_cfg).to(device)
        opt = torch.optim.Adam(est.parameters(), lr=train_cfg.lr)
        start, history, logs = 0, [], []
        if out_path.exists():
            ck = load_checkpoint(out_path)
            for saved, expected, section in ((ck["model_cfg"], model_cfg, "model"), (ck["cube_cfg"], cube_cfg, "cube")):
                if err := _config_mismatch(out_path, saved, expected, section):
                    raise err
            if not all(k in ck for k in ("optimizer", "epoch", "history")):
                raise UserError(f"{out_path}: cannot resume from this checkpoint (lacks optimizer, epoch "
                                "or history); delete it or use a different output path")
            _check_resumable(out_path, ck.get("training"), fingerprint)
            est.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optimizer"])
            start, history = ck["epoch"] + 1, list(ck["history"])
            logs = list(ck.get("logs", [{}] * len(history)))
        elif key in init:
            est.load_state_dict(load_estimator(init[key], model_cfg=model_cfg, cube_cfg=cube_cfg).state_dict())
            est.to(device)
        net = est
        if world_size > 1:
            net = torch.nn.parallel.DistributedDataParallel(
                est, device_ids=None if str(device) == "cpu" else [device])
        state[key] = {"est": est, "net": net, "opt": opt, "start": start, "history": history,
                      "path": out_path, "cfg": model_cfg, "logs": logs}
    data = AugmentedSamples(samples, aug_cfg, seed=train_cfg.seed, cube=cube_cfg,
                            facing_source=facing_source(any(uses_camera.values())))
    encoder = BatchEncoder(cube_cfg, lidar=any(st["est"].uses_lidar for st in state.values()),
                           camera=any(st["est"].uses_camera for st in state.values()),
                           num_joints=next(iter(models.values()))[0].num_joints)
    from tqdm import tqdm

    first = min(st["start"] for st in state.values())
    names = "+".join(st["cfg"].modality for st in state.values())
    for epoch in range(first, train_cfg.epochs):
        active = {k: st for k, st in state.items() if st["start"] <= epoch}
        data.set_epoch(epoch)
        order = rng_for(train_cfg.seed, "pose_shuffle", epoch).permutation(len(data))
        per_rank = len(order) // world_size
        if per_rank == 0:
            raise ValueError(f"samples: {len(order)} samples cannot be split over {world_size} ranks")
        shard = order[rank * per_rank:(rank + 1) * per_rank].tolist()  # equal step counts per rank
        loader = DataLoader(torch.utils.data.Subset(data, shard), batch_size=train_cfg.batch_size,
                            shuffle=False, collate_fn=encoder, num_workers=train_cfg.num_workers)
        sums = {k: [0.0, 0] for k in active}
        log_sums = {k: {} for k in active}
        for st in active.values():
            st["est"].train()
        bar = tqdm(loader, desc=f"pose {names} epoch {epoch + 1}/{train_cfg.epochs}",
                   disable=not train_cfg.progress or rank != 0, leave=False)
        steps = len(loader)
        for step, batch in enumerate(bar):
            batch = batch_to(batch, device)
            lr = train_cfg.lr_at((epoch + step / steps) / train_cfg.epochs)
            for k, st in active.items():
                for group in st["opt"].param_groups:
                    group["lr"] = lr
                pred, entropy = st["net"](batch["occupancy"], batch["heatmaps"], batch["center"])
                loss, logs = loss_fn(batch, {"joints": pred, "entropy": entropy})
                st["opt"].zero_grad(set_to_none=True)
                loss.backward()
                st["opt"].step()
                sums[k][0] += loss.item() * len(pred)
                sums[k][1] += len(pred)
                for name, value in (logs or {}).items():
                    acc = log_sums[k].setdefault(name, [0.0, 0])
                    acc[0] += float(value) * len(pred)
                    acc[1] += len(pred)
            bar.set_postfix({f"{k}_mm": f"{1000 * v[0] / max(v[1], 1):.0f}" for k, v in sums.items()})
        for k, st in active.items():
            total, n = sums[k]
            mean = total / max(n, 1)
            if world_size > 1:
                t = torch.tensor([total, float(n)], dtype=torch.float64)
                dist.all_reduce(t)
                mean = float(t[0] / t[1].clamp(min=1))
                for buf in st["est"].buffers():   # BatchNorm statistics: rank 0's, so all ranks agree
                    dist.broadcast(buf, src=0)
            st["history"].append(mean)
            st["logs"].append({n: v[0] / max(v[1], 1) for n, v in log_sums[k].items()})
            if rank == 0:
                save_checkpoint(st["path"], st["est"], st["opt"], epoch, st["history"], st["logs"], fingerprint)
        if on_epoch_end is not None and rank == 0:
            on_epoch_end(epoch, {k: st["est"] for k, st in active.items()})
        if world_size > 1:
            dist.barrier()
    return {k: (st["est"], st["history"]) for k, st in state.items()}

