"""Speed figures of the pose estimator (2 CPU cores), one `name: value` line each.

    python -m pipeline.pose.bench

pose_train_speedup_vs_paper_net  default (fast, fused) training samples/s over the paper network's,
                                 both built here at the same grid (BENCH_GRID = 32, batch 4), on the
                                 same pre-encoded input volumes (network forward + backward + Adam)
(the cube is the default study's, params.yaml `pose.cube`, at the bench grid: heatmap sigma, LiDAR
features, person-facing orientation)
pose_train_samples_per_s         default model (fast, fused) at the default grid, end to end through
                                 the training loop's own parts: augmentation (AugmentedSamples),
                                 batched input encoding (BatchEncoder), forward, backward, Adam step;
                                 batch 8 (TrainConfig default), after one warm-up batch
pose_train_encode_ms_per_sample  the data part of that (augmentation + encoding), ms per sample
pose_train_samples_per_s_worker  the same with the data path in one DataLoader worker process
                                 (train.num_workers: 1), overlapping the optimiser step
pose_infer_persons_per_s         default model, end to end (crop, occupancy, heatmaps,
                                 back-projection, network, soft-argmax), 8-person frames
pose_paper_train_samples_per_s   the paper network's training speed at BENCH_GRID (for the record)
The paper network is slow (about 1 sample/s at 32^3 on 2 quiet cores), so it runs 1 timed step (after a warm-up step).
"""
from __future__ import annotations

import time

import numpy as np
import torch

from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.infer import estimate_poses
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import encode_batch, synthetic_sample
from pipeline.pose.train import l1_joint_loss
from pipeline.pose.volume import CubeConfig
from pipeline.threads import torch_threads

BENCH_GRID = 32
BATCH = 4


def study_cube(grid: int = BENCH_GRID, params: str = "params.yaml") -> CubeConfig:
    """The default study's cube (params.yaml `pose.cube`: the fast model's heatmap sigma, LiDAR
    features and orientation) at `grid`, so the figures are the default model's; the dataclass
    default where params.yaml is absent (e.g. outside the repository)."""
    from pathlib import Path

    from sim.typed_config import read_params

    if not Path(params).is_file():
        return CubeConfig(grid=grid)
    cube = dict((read_params(params).get("pose") or {}).get("cube") or {})
    return CubeConfig(**{**cube, "grid": int(grid)})


def _batch(cube: CubeConfig, n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    return encode_batch([synthetic_sample(seed, i) for i in range(n)], cube)


def train_samples_per_s(est: PoseEstimator, batch: dict, steps: int) -> float:
    opt = torch.optim.Adam(est.parameters(), lr=1e-3)
    est.train()

    def step():
        pred, _ = est(batch["occupancy"], batch["heatmaps"], batch["center"])
        loss = l1_joint_loss(pred, batch["target"])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step()  # warm-up (allocator, oneDNN primitive selection)
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * len(batch["center"]) / (time.perf_counter() - t)


def train_end_to_end(cube: CubeConfig, est: PoseEstimator, batches: int = 4, batch_size: int = 8,
                     num_workers: int = 0) -> tuple[float, float]:
    """(samples/s, data ms per sample) of training `est` on fresh synthetic samples through the
    training loop's parts (augmentation, batched encoding, forward, backward, Adam step)."""
    from torch.utils.data import DataLoader

    from pipeline.pose.orient import facing_source
    from pipeline.pose.train import AugmentConfig, AugmentedSamples, BatchEncoder, supervised_l1

    samples = [synthetic_sample(1, i) for i in range(batch_size * (batches + 1))]
    data = AugmentedSamples(samples, AugmentConfig(), seed=0, cube=cube,
                            facing_source=facing_source(est.uses_camera))
    loader = DataLoader(data, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                        collate_fn=BatchEncoder(cube, lidar=est.uses_lidar, camera=est.uses_camera))
    opt = torch.optim.Adam(est.parameters(), lr=1e-3)
    est.train()

    def step(batch):
        pred, entropy = est(batch["occupancy"], batch["heatmaps"], batch["center"])
        loss, _ = supervised_l1(batch, {"joints": pred, "entropy": entropy})
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    it = iter(loader)
    step(next(it))  # warm-up (allocator, oneDNN primitive selection)
    data_s = 0.0
    t = time.perf_counter()
    for _ in range(batches):
        t0 = time.perf_counter()
        batch = next(it)
        data_s += time.perf_counter() - t0
        step(batch)
    n = batches * batch_size
    return n / (time.perf_counter() - t), 1e3 * data_s / n


def run(threads: int = 2, paper_steps: int = 1, fast_steps: int = 10, grid: int = BENCH_GRID) -> dict[str, float]:
    """All figures (see module docstring); torch's thread count is restored afterwards."""
    with torch_threads(threads):
        return _run(paper_steps, fast_steps, grid)


def _run(paper_steps: int, fast_steps: int, grid: int) -> dict[str, float]:
    torch.manual_seed(0)
    cube = study_cube(grid)
    batch = _batch(cube, BATCH)
    fast = PoseEstimator(PoseModelConfig(name="fast", modality="fused"), cube)
    paper = PoseEstimator(PoseModelConfig(name="paper", modality="fused"), cube)
    fast_sps = train_samples_per_s(fast, batch, fast_steps)
    paper_sps = train_samples_per_s(paper, batch, paper_steps)

    e2e_sps, encode_ms = train_end_to_end(cube, fast)
    # the same with the data path in a DataLoader worker (train.num_workers: 1), overlapping the step
    e2e_worker_sps, _ = train_end_to_end(cube, fast, num_workers=1)

    # end-to-end inference on 8-person frames
    fast.eval()
    frames = []
    for f in range(3):
        people = [synthetic_sample(2, 8 * f + i) for i in range(8)]
        frames.append(people)
    estimate_poses(fast, None, frames[0][0].cameras, np.stack([p.det2d for p in frames[0]]),
                   person_points=[p.points for p in frames[0]])  # warm-up
    t = time.perf_counter()
    n = 0
    for people in frames:
        # each synthetic person has its own rig; run them as one-person frames of that rig
        for p in people:
            estimate_poses(fast, None, p.cameras, p.det2d[None], person_points=[p.points])
            n += 1
    infer_single = n / (time.perf_counter() - t)
    # batched: 8 persons seen by one rig
    rig = frames[0][0].cameras
    from pipeline.pose.samples import detections_from_joints
    rng = np.random.default_rng(0)
    det = np.stack([detections_from_joints(p.joints15, rig, rng) for p in frames[0]])
    t = time.perf_counter()
    for _ in range(3):
        estimate_poses(fast, None, rig, det, person_points=[p.points for p in frames[0]])
    infer_batched = 3 * len(frames[0]) / (time.perf_counter() - t)
    return {"pose_train_speedup_vs_paper_net": fast_sps / paper_sps,
            "pose_train_samples_per_s": e2e_sps,
            "pose_train_encode_ms_per_sample": encode_ms,
            "pose_train_samples_per_s_worker": e2e_worker_sps,
            "pose_fast_net_train_samples_per_s": fast_sps,
            "pose_paper_train_samples_per_s": paper_sps,
            "pose_infer_persons_per_s": infer_batched,
            "pose_infer_persons_per_s_unbatched": infer_single,
            "pose_bench_grid": float(grid)}


def main(argv=None) -> None:
    import argparse

    # no options: the parser gives --help (which used to start the whole benchmark) and refuses typos
    argparse.ArgumentParser(prog="python -m pipeline.pose.bench", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter).parse_args(argv)
    for name, value in run().items():
        print(f"{name}: {value:.3f}")


if __name__ == "__main__":
    main()
