"""`frame_end_to_end_s`: wall time of the whole image + cloud path for one frame: person detection
in the merged cloud, the embedded 2D estimator on every (detected person, view) of the images
(pipeline.pose2d), and the fused 3D pose network for every detected person (pipeline.pose.infer).
Image decoding is included; reading the cloud from disk is not.

    python -m pipeline.frame_bench [--data DATASET] [--frame 0] [--threads 2] [--repeats 3]
        [--detector-checkpoint data/detect/pointpillars.pt] [--pose-checkpoint data/pose/fused.pt]

Without --data, one 10-person, 4-view basketball frame is simulated into a temporary folder with
full-resolution images (`render.scale=1.0`, the scale the estimator path needs, docs/pose.md) and
removed afterwards. Without a trained PointPillars checkpoint the clustering baseline detects (a
real detector that needs no training); without a pose checkpoint an untrained network of the
default configuration (fast, fused, grid 32) runs, whose cost does not depend on its weights. The
output says which (`frame_bench_detector`, `frame_bench_pose_net`)."""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from sim.errors import UserError, cli_entry

DETECT_CHECKPOINT = Path("data/detect/pointpillars.pt")
POSE_CHECKPOINT = Path("data/pose/fused.pt")
SIM_FRAME = ["rig=basketball", "frames=1", "render.scale=1.0", "output.progress=false", "output.workers=1"]


def _given(checkpoint, default, option) -> bool:
    """True when the checkpoint exists; a named one that is missing is an error, the default may be."""
    if checkpoint is None:
        return False
    if Path(checkpoint).is_file():
        return True
    if Path(checkpoint) != default:
        raise UserError(f"{option}: {checkpoint}: no such file")
    return False


def _detector(checkpoint):
    from pipeline.detect import ClusterDetector, DetectorConfig, load_detector

    if _given(checkpoint, DETECT_CHECKPOINT, "--detector-checkpoint"):
        return load_detector(checkpoint), f"pointpillars {checkpoint}"
    return ClusterDetector(DetectorConfig()), "clustering baseline (no trained PointPillars checkpoint)"


def _pose_net(checkpoint):
    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.train import load_estimator
    from pipeline.pose.volume import CubeConfig

    if _given(checkpoint, POSE_CHECKPOINT, "--pose-checkpoint"):
        return load_estimator(checkpoint), f"{checkpoint}"
    est = PoseEstimator(PoseModelConfig(name="fast", modality="fused"), CubeConfig(grid=32)).eval()
    return est, "untrained fast fused grid 32 (no checkpoint)"


def frame_seconds(fr, detector, pose2d, pose_net) -> tuple[dict, int]:
    """({stage: wall seconds} for detect, 2D (image decoding included), 3D and total; persons
    detected) on one sim.dataset.Frame."""
    from pipeline.pose.infer import estimate_poses
    from pipeline.pose2d.source import estimate_sim_frame

    t0 = time.perf_counter()
    det = detector(fr.points, fr.point_intensity)
    t1 = time.perf_counter()
    res = estimate_sim_frame(pose2d, fr, boxes=det.boxes)       # decodes the frame's images
    t2 = time.perf_counter()
    estimate_poses(pose_net, fr.points, fr.cameras, res.det2d, boxes=det.boxes)
    t3 = time.perf_counter()
    return {"detect": t1 - t0, "pose2d": t2 - t1, "pose3d": t3 - t2, "total": t3 - t0}, len(det)


def run(data=None, frame: int = 0, threads: int = 2, repeats: int = 3,
        detector_checkpoint=DETECT_CHECKPOINT, pose_checkpoint=POSE_CHECKPOINT) -> dict:
    from pipeline.pose2d.estimator import BlazePoseEstimator
    from pipeline.threads import torch_threads
    from sim.dataset import DatasetError, SimDataset

    if repeats < 1:
        raise UserError(f"--repeats: must be >= 1, got {repeats}")
    detector, det_name = _detector(detector_checkpoint)     # checked before any simulation
    pose_net, pose_name = _pose_net(pose_checkpoint)
    with tempfile.TemporaryDirectory(prefix="frame_bench_") as tmp, torch_threads(threads):
        if data is None:
            from sim.app import compose_config
            from sim.generate import generate_dataset

            data = generate_dataset(compose_config(SIM_FRAME), out=Path(tmp) / "frame")
            source = "simulated basketball frame (10 people, 4 views, render.scale=1.0)"
        else:
            source = str(data)
        ds = SimDataset(data)
        if not 0 <= frame < len(ds):
            raise DatasetError(f"--frame {frame}: {data} holds frames 0 to {len(ds) - 1}")
        fr = ds.frame(frame, labels=True)
        pose2d = BlazePoseEstimator(num_threads=threads)
        frame_seconds(fr, detector, pose2d, pose_net)             # warm-up (weight packing, kernels)
        times, found = [], 0
        for _ in range(repeats):
            dt, found = frame_seconds(fr, detector, pose2d, pose_net)
            times.append(dt)
    total = [t["total"] for t in times]
    # stages of the median run, so that they add up to frame_end_to_end_s
    median_run = times[int(np.argsort(total)[len(total) // 2])]
    return {"frame_end_to_end_s": median_run["total"], "frame_end_to_end_min_s": float(np.min(total)),
            **{f"frame_{k}_s": median_run[k] for k in ("detect", "pose2d", "pose3d")},
            "frame_bench_persons_detected": found, "frame_bench_persons_labelled": len(fr.person_ids),
            "frame_bench_views": len(fr.cameras), "frame_bench_threads": threads,
            "frame_bench_load_average_1min": os.getloadavg()[0],
            "frame_bench_detector": det_name, "frame_bench_pose_net": pose_name, "frame_bench_data": source}


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pipeline.frame_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="a simulated dataset with images (default: simulate one frame)")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--detector-checkpoint", default=str(DETECT_CHECKPOINT))
    ap.add_argument("--pose-checkpoint", default=str(POSE_CHECKPOINT))
    args = ap.parse_args(argv)
    for k, v in run(args.data, args.frame, args.threads, args.repeats, args.detector_checkpoint,
                    args.pose_checkpoint).items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
