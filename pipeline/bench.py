"""Pipeline speed figures, one `name: value` line each (recorded in docs/benchmarks.md).

    python -m pipeline.bench [--skip-pose] [--skip-detect] [--skip-pose2d] [--skip-frame] [--grid 32]

- detect_latency_ms (PointPillars and the clustering baseline) on one basketball-sized frame:
  pipeline.detect.bench
- pose_train_speedup_vs_paper_net, pose_train_samples_per_s (end to end: augmentation, batched
  input encoding, forward, backward, step; default model and grid, 2 threads),
  pose_infer_persons_per_s: pipeline.pose.bench (the paper's three-V2V network is built in the
  same process at the same grid)
- pose2d_ms_per_person_view: pipeline.pose2d.bench (the embedded 2D estimator, 2 threads)
- frame_end_to_end_s: pipeline.frame_bench (detect + 2D estimator + 3D pose for one simulated
  10-person, 4-view basketball frame at render.scale=1.0, 2 threads)
"""
from __future__ import annotations

import argparse

from sim.errors import UserError, cli_entry


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skip-detect", action="store_true")
    ap.add_argument("--skip-pose", action="store_true")
    ap.add_argument("--skip-pose2d", action="store_true")
    ap.add_argument("--skip-frame", action="store_true", help="skip frame_end_to_end_s (simulates one frame)")
    ap.add_argument("--grid", type=int, default=32, help="pose cube grid for the speed comparison")
    args = ap.parse_args(argv)
    if args.grid < 4:
        raise UserError(f"--grid: must be >= 4, got {args.grid}")
    figures = {}
    if not args.skip_detect:
        from pipeline.detect import bench as detect_bench

        figures.update(detect_bench.run())
    if not args.skip_pose:
        from pipeline.pose import bench as pose_bench

        figures.update(pose_bench.run(grid=args.grid))
    if not args.skip_pose2d:
        from pipeline.pose2d import bench as pose2d_bench

        figures.update(pose2d_bench.run())
    if not args.skip_frame:
        from pipeline import frame_bench

        figures.update(frame_bench.run())
    for k, v in figures.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
