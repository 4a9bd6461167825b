"""Supervised training of the volumetric pose network on per-person samples.

L1 loss on the 15 joint positions (metres; missing labels masked), Adam (paper: lr 1e-3, batch 8),
on-the-fly augmentation, one checkpoint per epoch written atomically (tmp file + os.replace) and
resumed automatically, seeded end to end (the augmentation of sample i in epoch e is drawn from
rng_for(seed, "pose_aug", e, i), so a resumed run reproduces an uninterrupted one exactly), tqdm
progress, and torch DDP when started under torchrun (or by `train(..., rank, world_size)` with an
initialised process group). Checkpoints load with torch.load(weights_only=True).
"""
from __future__ import annotations

import argparse
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Dataset

from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import PersonSample, encode_sample
from pipeline.pose.volume import CubeConfig
from sim.geometry import Camera, rotation_z
from sim.atomic import atomic_path
from sim.rng import rng_for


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


@dataclass
class TrainConfig:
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
        if self.epochs < 1:
            raise ValueError(f"epochs: must be >= 1, got {self.epochs}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size: must be >= 1, got {self.batch_size}")
        if not self.lr > 0:
            raise ValueError(f"lr: must be > 0, got {self.lr}")
        if self.num_workers < 0:
            raise ValueError(f"num_workers: must be >= 0, got {self.num_workers}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule: must be one of {list(LR_SCHEDULES)}, got {self.lr_schedule!r}")
        if not 0 <= self.lr_min_factor <= 1:
            raise ValueError(f"lr_min_factor: must be in [0, 1], got {self.lr_min_factor}")

    def lr_at(self, progress: float) -> float:
        """Learning rate at `progress` in [0, 1] of the whole run (a function of the step only, so
        a resumed run follows the same schedule)."""
        if self.lr_schedule == "constant":
            return self.lr
        low = self.lr * self.lr_min_factor
        return low + (self.lr - low) * 0.5 * (1 + math.cos(math.pi * min(max(progress, 0.0), 1.0)))


LR_SCHEDULES = ("constant", "cosine")


# --- augmentation -------------------------------------------------------------------------------
def rotate_sample_z(sample: PersonSample, angle: float, pivot=None) -> PersonSample:
    """Rotate the world about the vertical axis through `pivot` (default: the cube centre).

    Points and joints rotate; every camera is re-posed so that it sees the rotated scene exactly
    as it saw the original one (R' = R Rz^T, t' = t + R c - R Rz^T c), so the 2D detections stay
    valid without change."""
    c = np.asarray(sample.center if pivot is None else pivot, dtype=np.float64)
    Rz = rotation_z(angle)

    def rot(X):
        return None if X is None else (np.asarray(X) - c) @ Rz.T + c

    cams = []
    for cam in sample.cameras:
        R2 = cam.R @ Rz.T
        cams.append(Camera(K=cam.K, R=R2, t=cam.t + cam.R @ c - R2 @ c, width=cam.width,
                           height=cam.height, dist=cam.dist, name=cam.name))
    return PersonSample(points=rot(sample.points), center=rot(sample.center), cameras=cams,
                        det2d=sample.det2d, joints15=rot(sample.joints15), person_id=sample.person_id,
                        frame_index=sample.frame_index, meta=dict(sample.meta))


def augment(sample: PersonSample, cfg: AugmentConfig, rng: np.random.Generator) -> PersonSample:
    """One random training view of a sample (see AugmentConfig)."""
    if not cfg.enabled:
        return sample
    s = rotate_sample_z(sample, np.radians(rng.uniform(-cfg.rotate_z, cfg.rotate_z)))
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
    return PersonSample(points=pts, center=center, cameras=s.cameras, det2d=det, joints15=s.joints15,
                        person_id=s.person_id, frame_index=s.frame_index, meta=s.meta)


class EncodedSamples(Dataset):
    """Encodes (optionally augmented) PersonSamples into network inputs. `set_epoch` selects the
    augmentation draw, so every (epoch, index) pair is reproducible."""

    def __init__(self, samples: Sequence[PersonSample], cube: CubeConfig, model: PoseModelConfig,
                 aug: AugmentConfig | None = None, seed: int = 0):
        self.samples, self.cube, self.model, self.aug, self.seed = samples, cube, model, aug, seed
        self.epoch = 0
        from pipeline.pose.nets import input_channels
        lidar_ch, heat_ch = input_channels(model.modality, model.num_joints)
        self.lidar, self.camera = lidar_ch > 0, heat_ch > 0

    def set_epoch(self, epoch: int):
        self.epoch = int(epoch)

    def __len__(self):
        return len(self.samples)

    def __getitem__(self, i):
        s = self.samples[i]
        if self.aug is not None:
            s = augment(s, self.aug, rng_for(self.seed, "pose_aug", self.epoch, i))
        enc = encode_sample(s, self.cube, lidar=self.lidar, camera=self.camera,
                            num_joints=self.model.num_joints)
        return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in enc.items()}


def l1_joint_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error over finite target coordinates (missing joints masked)."""
    ok = torch.isfinite(target)
    diff = (pred - torch.nan_to_num(target)).abs() * ok
    return diff.sum() / ok.sum().clamp(min=1)


# --- checkpoints --------------------------------------------------------------------------------
def save_checkpoint(path, estimator: PoseEstimator, optimizer, epoch: int, history: list[float]):
    with atomic_path(path) as tmp:  # a crash leaves the previous checkpoint intact
        torch.save({"model": estimator.state_dict(), "optimizer": optimizer.state_dict() if optimizer else {},
                    "epoch": int(epoch), "history": [float(h) for h in history],
                    "model_cfg": asdict(estimator.model_cfg), "cube_cfg": asdict(estimator.cube_cfg)}, tmp)


def load_checkpoint(path) -> dict:
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: checkpoint not found") from None
    except Exception as exc:  # corrupt / foreign file
        raise ValueError(f"{path}: not a readable pose checkpoint ({exc})") from None


def load_estimator(path, device="cpu") -> PoseEstimator:
    """A trained PoseEstimator in eval mode from a checkpoint written by `train`."""
    ck = load_checkpoint(path)
    for key in ("model", "model_cfg", "cube_cfg"):
        if key not in ck:
            raise ValueError(f"{path}: checkpoint lacks '{key}'")
    est = PoseEstimator(PoseModelConfig(**ck["model_cfg"]), CubeConfig(**ck["cube_cfg"]))
    est.load_state_dict(ck["model"])
    return est.to(device).eval()


# --- training loop ------------------------------------------------------------------------------
def _collate(items):
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def train(samples: Sequence[PersonSample], out_path, model_cfg: PoseModelConfig | None = None,
          cube_cfg: CubeConfig | None = None, train_cfg: TrainConfig | None = None,
          aug_cfg: AugmentConfig | None = None, rank: int = 0, world_size: int = 1,
          device: str | torch.device = "cpu") -> list[float]:
    """Train (or resume) and return the mean training loss (m) per epoch; see `fit`."""
    return fit(samples, out_path, model_cfg, cube_cfg, train_cfg, aug_cfg, rank, world_size, device)[1]


def fit(samples: Sequence[PersonSample], out_path, model_cfg: PoseModelConfig | None = None,
        cube_cfg: CubeConfig | None = None, train_cfg: TrainConfig | None = None,
        aug_cfg: AugmentConfig | None = None, rank: int = 0, world_size: int = 1,
        device: str | torch.device = "cpu") -> tuple[PoseEstimator, list[float]]:
    """Train (or resume training of) a PoseEstimator on `samples`, writing `out_path` after every
    epoch. Under DDP (world_size > 1, process group initialised by the caller) every rank trains on
    its shard of each epoch's shuffled order; only rank 0 writes. Returns the estimator (this
    rank's copy) and the mean loss per epoch."""
    model_cfg = model_cfg or PoseModelConfig()
    out = fit_many(samples, {"model": (model_cfg, out_path)}, cube_cfg, train_cfg, aug_cfg, rank,
                   world_size, device)
    return out["model"]


def fit_many(samples: Sequence[PersonSample], models: dict[str, tuple[PoseModelConfig, str | Path]],
             cube_cfg: CubeConfig | None = None, train_cfg: TrainConfig | None = None,
             aug_cfg: AugmentConfig | None = None, rank: int = 0, world_size: int = 1,
             device: str | torch.device = "cpu", on_epoch_end=None
             ) -> dict[str, tuple[PoseEstimator, list[float]]]:
    """Train several models (e.g. the fused, LiDAR-only and camera-only variants) in lockstep on
    the same augmented batches, so each batch is encoded once for all of them. Every model gets
    exactly the weights it would get trained alone by `fit` (same seed, same batches; a model
    ignores the inputs of the modality it does not use), its own optimizer and its own
    checkpoint; resuming continues each model from its own last epoch. `on_epoch_end(epoch,
    {name: estimator})`, if given, is called on rank 0 after each epoch's checkpoints are written
    (e.g. for a validation curve)."""
    cube_cfg = cube_cfg or CubeConfig()
    train_cfg, aug_cfg = train_cfg or TrainConfig(), aug_cfg if aug_cfg is not None else AugmentConfig()
    if len(samples) == 0:
        raise ValueError("samples: the training set is empty")
    if not models:
        raise ValueError("models: nothing to train")
    state = {}
    for key, (model_cfg, out_path) in models.items():
        out_path = Path(out_path)
        torch.manual_seed(train_cfg.seed)
        est = PoseEstimator(model_cfg, cube_cfg).to(device)
        opt = torch.optim.Adam(est.parameters(), lr=train_cfg.lr)
        start, history = 0, []
        if out_path.exists():
            ck = load_checkpoint(out_path)
            if ck.get("model_cfg") != asdict(model_cfg) or ck.get("cube_cfg") != asdict(cube_cfg):
                raise ValueError(f"{out_path}: checkpoint was trained with another model/cube config; "
                                 "delete it or use a different output path")
            est.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optimizer"])
            start, history = ck["epoch"] + 1, list(ck["history"])
        net = est
        if world_size > 1:
            net = torch.nn.parallel.DistributedDataParallel(
                est, device_ids=None if str(device) == "cpu" else [device])
        state[key] = {"est": est, "net": net, "opt": opt, "start": start, "history": history,
                      "path": out_path, "cfg": model_cfg}
    union = PoseModelConfig(num_joints=next(iter(models.values()))[0].num_joints)  # fused: both inputs
    data = EncodedSamples(samples, cube_cfg, union, aug_cfg, seed=train_cfg.seed)
    lidar_needed = any(st["est"].uses_lidar for st in state.values())
    camera_needed = any(st["est"].uses_camera for st in state.values())
    data.lidar, data.camera = lidar_needed, camera_needed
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
                            shuffle=False, collate_fn=_collate, num_workers=train_cfg.num_workers)
        sums = {k: [0.0, 0] for k in active}
        for st in active.values():
            st["est"].train()
        bar = tqdm(loader, desc=f"pose {names} epoch {epoch + 1}/{train_cfg.epochs}",
                   disable=not train_cfg.progress or rank != 0, leave=False)
        steps = len(loader)
        for step, batch in enumerate(bar):
            batch = {k: v.to(device) for k, v in batch.items()}
            lr = train_cfg.lr_at((epoch + step / steps) / train_cfg.epochs)
            for k, st in active.items():
                for group in st["opt"].param_groups:
                    group["lr"] = lr
                pred, _ = st["net"](batch["occupancy"], batch["heatmaps"], batch["center"])
                loss = l1_joint_loss(pred, batch["target"])
                st["opt"].zero_grad(set_to_none=True)
                loss.backward()
                st["opt"].step()
                sums[k][0] += loss.item() * len(pred)
                sums[k][1] += len(pred)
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
            if rank == 0:
                save_checkpoint(st["path"], st["est"], st["opt"], epoch, st["history"])
        if on_epoch_end is not None and rank == 0:
            on_epoch_end(epoch, {k: st["est"] for k, st in active.items()})
        if world_size > 1:
            dist.barrier()
    return {k: (st["est"], st["history"]) for k, st in state.items()}


def main(argv=None):
    """torchrun entry point: `torchrun --nproc_per_node N -m pipeline.pose.train --params params.yaml
    --variant fused` trains one variant on data/sim/train with DDP (gloo on CPU, nccl on GPU)."""
    from pipeline.pose.stage import PoseStageConfig, load_stage_config, training_samples

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--variant", default="fused", choices=["fused", "lidar_only", "camera_only"])
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    cfg: PoseStageConfig = load_stage_config(args.params)
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    device = "cpu"
    if world_size > 1:
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend)
        if torch.cuda.is_available():
            device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
            torch.cuda.set_device(device)
    elif torch.cuda.is_available():
        device = "cuda"
    samples = training_samples(cfg)
    out = args.out or str(Path(cfg.out_dir) / f"{args.variant}.pt")
    train(samples, out, cfg.model_config(args.variant), cfg.cube, cfg.train, cfg.augment,
          rank=rank, world_size=world_size, device=device)
    if world_size > 1:
        dist.destroy_process_group()


if __name__ == "__main__":
    main()
