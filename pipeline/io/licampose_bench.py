"""Reading a long LiCamPose-layout sequence frame after frame: milliseconds a frame with one
LiCamPoseFolder (each folder listed once) against load_licampose per frame (every folder listed
again for each frame, as every loader did before session 25).

    python -m pipeline.io.licampose_bench [--frames 1000] [--persons 10] [--views 4] [--sample 50]

A synthetic BasketBall-layout folder of FRAMES frames, PERSONS persons and VIEWS views (the
calibration, a 2,000-point scene cloud per frame, a 300-point cloud per person, a 2D pose per
person and view: FRAMES x (1 + PERSONS x (1 + VIEWS)) files) is written to a temporary folder and
removed afterwards; SAMPLE frames spread over the sequence are loaded both ways and compared
(they must be equal). The figures are file-system bound: they depend on the machine's disk and
page cache (the folder was just written, so it is cached).
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from sim.errors import UserError, cli_entry


def write_sequence(root: Path, frames: int, persons: int, views: int, seed: int = 0) -> None:
    """A synthetic BasketBall-layout sequence (see the module docstring) under `root`."""
    from pipeline.io.licampose_export import _pose_json, calibration_entry, write_pcd, write_ply
    from sim.geometry import Camera, look_at_rotation

    rng = np.random.default_rng(seed)
    cams = []
    for v in range(views):
        a = 2 * np.pi * v / views
        eye = np.array([8 * np.cos(a), 8 * np.sin(a), 3.0])
        R = look_at_rotation(eye, [0.0, 0.0, 1.0])
        cams.append(Camera(K=[[1000, 0, 1024], [0, 1000, 768], [0, 0, 1]], R=R, t=-R @ eye, width=2048, height=1536))
    root.mkdir(parents=True)
    (root / "calibration.json").write_text(json.dumps({str(v): calibration_entry(c) for v, c in enumerate(cams)}))
    for d in ["points_pcd_roi", "points_ped"] + [f"pose_2d_ped/camera_{v}" for v in range(views)]:
        (root / d).mkdir(parents=True)
    pose = np.column_stack([rng.uniform(0, 2000, (15, 2)), np.full(15, 0.9)])
    for t in range(frames):
        write_pcd(root / "points_pcd_roi" / f"{t:06d}.pcd", rng.normal(size=(2000, 3)), np.zeros(2000))
        for p in range(1, persons + 1):
            write_ply(root / "points_ped" / f"{t:06d}_{p:03d}.ply", rng.normal(size=(300, 3)))
            for v in range(views):
                (root / "pose_2d_ped" / f"camera_{v}" / f"{t:06d}_{p:03d}.json").write_text(_pose_json(pose))


def _same(a, b) -> bool:
    return (np.array_equal(a.points, b.points) and np.array_equal(a.person_ids, b.person_ids)
            and np.array_equal(a.det2d, b.det2d, equal_nan=True)
            and all(np.array_equal(p, q) for p, q in zip(a.person_points, b.person_points)))


@cli_entry
def main(argv=None) -> None:
    from pipeline.io.licampose import LiCamPoseFolder, load_licampose

    ap = argparse.ArgumentParser(prog="python -m pipeline.io.licampose_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--persons", type=int, default=10)
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--sample", type=int, default=50, help="frames loaded each way, spread over the sequence")
    args = ap.parse_args(argv)
    for key in ("frames", "persons", "views", "sample"):
        if getattr(args, key) < 1:
            raise UserError(f"--{key}: must be at least 1, got {getattr(args, key)}")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "seq"
        t0 = time.perf_counter()
        write_sequence(root, args.frames, args.persons, args.views)
        print(f"licampose_bench_folder: {args.frames} frames x {args.persons} persons x {args.views} views, "
              f"{args.frames * (1 + args.persons * (1 + args.views))} files, written in {time.perf_counter() - t0:.1f} s")
        sample = sorted({int(f) for f in np.linspace(0, args.frames - 1, min(args.sample, args.frames))})
        t0 = time.perf_counter()
        folder = LiCamPoseFolder(root)
        frames = folder.frames                  # lists the folders, once
        t_list = time.perf_counter() - t0
        t0 = time.perf_counter()
        indexed = [folder.load(f) for f in sample]
        t_index = time.perf_counter() - t0
        t0 = time.perf_counter()
        per_call = [load_licampose(root, f) for f in sample]
        t_call = time.perf_counter() - t0
        if len(frames) != args.frames or not all(_same(a, b) for a, b in zip(indexed, per_call)):
            raise UserError("licampose_bench: the two ways of loading disagree")   # a bug, said so, not timed
        print(f"licampose_bench_listing_s: {t_list:.2f} (one LiCamPoseFolder's listing of every folder, once)")
        print(f"licampose_bench_folder_ms_per_frame: {1e3 * t_index / len(sample):.1f} "
              f"(then each of {len(sample)} frames loaded from it)")
        print(f"licampose_bench_per_call_ms_per_frame: {1e3 * t_call / len(sample):.1f} "
              f"(load_licampose for each of the {len(sample)} frames)")


if __name__ == "__main__":
    main()
