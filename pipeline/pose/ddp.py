"""Multi-process (DDP) pretraining of one pose variant, the torchrun entry point:

    torchrun --nproc_per_node N -m pipeline.pose.ddp --params params.yaml --variant fused

It reads the pose stage's config and training samples (pipeline.pose.stage) and trains with
pipeline.pose.train.train. It lives apart from train.py so that the layers run one way:
stage -> train, never train -> stage.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch
import torch.distributed as dist

from pipeline.pose.stage import PoseStageConfig, load_stage_config, training_samples
from pipeline.pose.train import train
from sim.errors import cli_entry


@cli_entry
def main(argv=None):
    """torchrun entry point: `torchrun --nproc_per_node N -m pipeline.pose.ddp --params params.yaml
    --variant fused` trains one variant on data/sim/train with DDP (gloo on CPU, nccl on GPU)."""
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
