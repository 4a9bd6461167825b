"""Write a simulated dataset in the LiCamPose BasketBall folder layout (what pipeline.io.licampose reads).

    python -m pipeline.io.licampose_export data/sim/target_adapt /tmp/court/target_adapt [--frames 0-9]

Why: code written for the authors' datasets (and this project's LiCamPose paths: pose inference,
2D estimation, adaptation to your own captures, pipeline.captures) can then run on any
simulated rig, and a simulated copy tells how far those paths agree with the study's own.

What is written, per frame t (FORMAT.md of ../shared/licampose_examples, BasketBall):
- calibration.json: one entry per view ("0", "1", ...): R (world -> camera), T, fx, fy, cx, cy,
  k [k1, k2, k3], p [p1, p2], and `width` / `height` (an extension the importer reads, since a
  simulated rig need not have the LiCamPose cameras' 2048 x 1536).
- points_pcd_roi/{t:06d}.pcd: the scene cloud, binary PCD, x y z intensity float32 (exact).
- points_ped/{t:06d}_{id:03d}.ply: each person's points (the simulator's point labels), binary
  PLY, double x y z; id = track id + 1; none for a person without points (counted).
- pose_2d_ped/camera_{v}/{t:06d}_{id:03d}.json: 15 [u, v, score] for every person-view with a
  detected joint (missed joints as [0, 0, 0], which the importer reads as missing); a view's
  false positives (the simulator's unordered detection lists hold them) as ids
  10000 + 1000 v + k, a different id in every view, with no cloud.
The 2D poses are undistorted when the rig has lens distortion (the layout's poses are, and the
importer projects with k = p = 0), so a distortion-free rig's copy holds its pixels unchanged.
3D joints are not written (the BasketBall layout has none). Writes go to a temporary folder
renamed into place; an existing OUT is an error.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

import numpy as np

from sim.atomic import remove_dead_temporaries, temp_name
from sim.errors import UserError, cli_entry

FALSE_POSITIVE_ID = 10000


def write_pcd(path: Path, points: np.ndarray, intensity: np.ndarray) -> None:
    n = len(points)
    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\n"
              f"COUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
    body = np.column_stack([np.asarray(points, "<f4").reshape(-1, 3), np.asarray(intensity, "<f4").reshape(-1)])
    path.write_bytes(header.encode() + np.ascontiguousarray(body, "<f4").tobytes())


def write_ply(path: Path, points: np.ndarray) -> None:
    pts = np.asarray(points, "<f8").reshape(-1, 3)
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pts)}\nproperty double x\n"
              "property double y\nproperty double z\nend_header\n")
    path.write_bytes(header.encode() + pts.tobytes())


def calibration_entry(cam) -> dict:
    k1, k2, p1, p2, k3 = (float(x) for x in cam.dist)
    return {"R": np.asarray(cam.R).tolist(), "T": np.asarray(cam.t).reshape(3, 1).tolist(),
            "fx": float(cam.K[0, 0]), "fy": float(cam.K[1, 1]), "cx": float(cam.K[0, 2]), "cy": float(cam.K[1, 2]),
            "k": [k1, k2, k3], "p": [p1, p2], "width": int(cam.width), "height": int(cam.height)}


def undistorted(det: np.ndarray, cam) -> np.ndarray:
    """(..., 15, 3) [u, v, score] in the pixels of `cam` without its lens distortion."""
    from pipeline.baselines.dlt import undistort_pixels

    if not np.any(cam.dist):
        return det
    out = np.array(det, np.float64)
    out[..., :2] = undistort_pixels(cam, out[..., :2])
    return out


def _pose_json(det: np.ndarray) -> str:
    rows = [[0.0, 0.0, 0.0] if not (s > 0 and np.isfinite(u) and np.isfinite(v)) else [float(u), float(v), float(s)]
            for u, v, s in np.asarray(det, np.float64)]
    return json.dumps(rows)


def _same(a, b) -> bool:
    return np.array_equal(np.asarray(a, np.float64), np.asarray(b, np.float64), equal_nan=True)


def export_frame(fr, out: Path) -> dict:
    """Write one labelled sim.dataset Frame into the folder `out`; returns counts."""
    t = int(fr.index)
    write_pcd(out / "points_pcd_roi" / f"{t:06d}.pcd", fr.points, fr.point_intensity)
    counts = {"persons": 0, "no_points": 0, "person_views": 0, "false_positives": 0}
    for p, pid in enumerate(fr.person_ids):
        own = fr.points[fr.point_person == pid]
        if len(own):   # a person no LiDAR return hit has no cloud file (its 2D poses still name it)
            write_ply(out / "points_ped" / f"{t:06d}_{int(pid) + 1:03d}.ply", own)
            counts["persons"] += 1
        else:
            counts["no_points"] += 1
    for v, cam in enumerate(fr.cameras):
        folder = out / "pose_2d_ped" / f"camera_{v}"
        for p, pid in enumerate(fr.person_ids):
            if (fr.det2d[p, v, :, 2] > 0).any():
                (folder / f"{t:06d}_{int(pid) + 1:03d}.json").write_text(_pose_json(undistorted(fr.det2d[p, v], cam)))
                counts["person_views"] += 1
        listed = fr.detections[v] if fr.detections is not None else []
        fps = [d for d in listed if not any(_same(d, fr.det2d[p, v]) for p in range(len(fr.person_ids)))]
        for k, d in enumerate(fps):
            (folder / f"{t:06d}_{FALSE_POSITIVE_ID + 1000 * v + k:03d}.json").write_text(_pose_json(undistorted(d, cam)))
        counts["false_positives"] += len(fps)
    return counts


def export(dataset, out, frames=None) -> dict:
    """Write frames (default all) of the simulated dataset folder `dataset` to the new folder `out`."""
    from sim.dataset import SimDataset

    out = Path(out)
    if out.exists():
        raise UserError(f"{out}: already exists (choose a new folder)")
    ds = SimDataset(dataset)
    frames = list(range(len(ds))) if frames is None else list(frames)
    bad = [f for f in frames if not 0 <= f < len(ds)]
    if bad:
        raise UserError(f"--frames: {dataset} holds frames 0 to {len(ds) - 1}, not {bad[0]}")
    # this process's own temporary folder (a parallel export is left alone); those of killed
    # exports are removed
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_dead_temporaries(out.parent, out.name)
    tmp = out.with_name(temp_name(out.name))
    for sub in ("points_pcd_roi", "points_ped"):
        (tmp / sub).mkdir(parents=True)
    try:
        counts = _export_frames(ds, frames, tmp, dataset)
    except BaseException:            # an error or an interrupt leaves no partial copy behind
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        os.rename(tmp, out)
    except OSError:   # another export to `out` finished first: its copy is kept
        shutil.rmtree(tmp, ignore_errors=True)
        raise UserError(f"{out}: appeared while this export ran (another export to it?); nothing replaced") from None
    return counts


def _export_frames(ds, frames, tmp: Path, dataset) -> dict:
    counts = {"frames": 0, "persons": 0, "no_points": 0, "person_views": 0, "false_positives": 0}
    cameras = None
    for i in frames:
        fr = ds.frame(i, labels=True)
        if cameras is None:
            cameras = fr.cameras
            if not cameras:   # the layout is cameras + clouds; its readers need a calibrated view
                raise UserError(f"{dataset}: the rig has no camera, and the LiCamPose layout needs at least "
                                "one calibrated view (run the lidar_only network on the dataset itself: "
                                "python -m pipeline.pose.infer --sim)")
            (tmp / "calibration.json").write_text(json.dumps({str(v): calibration_entry(c) for v, c in
                                                              enumerate(cameras)}, indent=1))
            for v in range(len(cameras)):
                (tmp / "pose_2d_ped" / f"camera_{v}").mkdir(parents=True)
        for k, n in export_frame(fr, tmp).items():
            counts[k] += n
        counts["frames"] += 1
    return counts


@cli_entry
def main(argv=None):
    from pipeline.cli import parse_frames

    ap = argparse.ArgumentParser(prog="python -m pipeline.io.licampose_export", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="a simulated dataset folder (sim.stage / python -m sim output)")
    ap.add_argument("out", help="the new LiCamPose-layout folder")
    ap.add_argument("--frames", default=None, help="e.g. 0-9 or 0,5,7 (default: all)")
    args = ap.parse_args(argv)
    counts = export(args.dataset, args.out, parse_frames(args.frames))
    print(f"{args.out}: {counts['frames']} frames, {counts['persons']} person clouds "
          f"({counts['no_points']} persons without LiDAR points have none), "
          f"{counts['person_views']} 2D poses, {counts['false_positives']} false positives")


if __name__ == "__main__":
    main()
