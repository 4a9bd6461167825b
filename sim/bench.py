"""Simulator speed figures, one `name: value` line each (recorded in docs/benchmarks.md).

    python -m sim.bench [--frames 20] [--skip-render]

- lidar_scan_efficiency, lidar_scene_build_ms, raycaster rates, render_overhead: sim.sensor_bench
- basketball_frames_per_s: LiDAR + labels + simulated 2D (no images), 10 people, 4 x Mid-100, 10 Hz
- shard_scaling_2_workers: dataset throughput with 2 worker processes / 1 worker process
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from sim.app import compose_config


def basketball_frames_per_s(frames: int = 20) -> dict:
    from sim.generate import FrameSimulator

    cfg = compose_config(["rig=basketball", "render=none", f"frames={frames + 1}"])
    sim = FrameSimulator(cfg)
    sim.simulate(0)  # warm-up: model caches, first BVH build
    t0 = time.perf_counter()
    for i in range(1, frames + 1):
        sim.simulate(i)
    dt = time.perf_counter() - t0
    return {"basketball_frames_per_s": frames / dt}


def shard_scaling(frames_per_shard: int = 5, shards: int = 8) -> dict:
    """Dataset throughput (frames/s, Parquet writing included) with 1 and 2 worker processes.

    Steady state: the simulator of each process (anny model, avatars, ray-casting proxy) and the
    worker pool are warmed up by a first run, as they are in any long generation; the cold figure,
    with process start-up, is reported beside it."""
    from sim.generate import generate_dataset

    cfg = compose_config(["rig=basketball", "render=none", "output.progress=false",
                          f"frames={frames_per_shard * shards}", f"output.shard_frames={frames_per_shard}"])
    rates, cold = {}, {}
    tmp = Path(tempfile.mkdtemp(prefix="licam-bench-"))
    try:
        for workers in (1, 2):
            t0 = time.perf_counter()
            generate_dataset(cfg, out=tmp / f"cold{workers}", workers=workers)
            cold[workers] = cfg.frames / (time.perf_counter() - t0)
            t0 = time.perf_counter()
            generate_dataset(cfg, out=tmp / f"w{workers}", workers=workers)
            rates[workers] = cfg.frames / (time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"shard_frames_per_s_1_worker": rates[1], "shard_frames_per_s_2_workers": rates[2],
            "shard_scaling_2_workers": rates[2] / rates[1],
            "shard_scaling_2_workers_cold_start": cold[2] / cold[1]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--skip-render", action="store_true")
    ap.add_argument("--skip-scaling", action="store_true")
    args = ap.parse_args(argv)
    from sim import sensor_bench

    figures = {}
    figures.update(sensor_bench.lidar_scan_efficiency())
    figures.update(sensor_bench.raycaster_comparison())
    if not args.skip_render:
        figures.update(sensor_bench.render_overhead())
    figures.update(basketball_frames_per_s(args.frames))
    if not args.skip_scaling:
        figures.update(shard_scaling())
    for k, v in figures.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
