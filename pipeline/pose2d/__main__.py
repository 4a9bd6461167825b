"""Estimate 2D poses for every person and view of a LiCamPose folder's frame, or of a sequence.

    python -m pipeline.pose2d DIR [--frame 0 | --frames all|0-99|0,5,7] [--out OUT]
                                  [--persons clouds|detect] [--compare-provided] [--triangulate]

Persons come from the folder's per-person clouds (points_ped/, `--persons clouds`, the default
when present) or from the detector run on the scene cloud (`--persons detect`: the clustering
baseline, or PointPillars with `--detector-checkpoint`). The poses are written to OUT (default
data/pose2d/<DIR name>) in the folder's own layout, plus OUT/pose2d_summary.json (per person and
view: kept or why dropped, pose flag). `--compare-provided` prints
`pose2d_mean_px_vs_provided: X` and `pose2d_pck10_vs_provided: Y` against the folder's own 2D
poses; `--triangulate` DLT-triangulates the estimated 2D over the views and prints each person's bone
length range (a rough check needing no pose network: one wrong limb in one view moves a plain
DLT far).

A sequence (--frames): the folder is listed once and the estimator loaded once; each frame's poses
are written, then its summary (OUT/pose2d_frames/<frame:06d>.json, with the settings), so an
interrupted run resumes: a rerun keeps the frames done with the same settings (and refuses a
folder written with others, naming the setting). OUT/pose2d_summary.json lists the frames, the
persons and the frames skipped with the reason (no image in any view; no cloud to detect in);
--compare-provided prints the figures pooled over the frames (weighted by their joints).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from sim.atomic import write_text_atomic
from sim.errors import UserError, cli_entry


def _frame_summary(fr, fp) -> dict:
    """What pose2d_summary.json says of one frame: per person and view, kept or why dropped."""
    res, ids, boxes = fp.result, fp.person_ids, fp.boxes
    return {"frame": int(fr.index), "persons_from": fp.persons_from,
            "persons": [{"person_id": int(pid), "note": res.notes[p], "corrections": res.corrections[p],
                         "views": {fr.cameras[v].name: {"status": res.status[p][v],
                                                        "flag": None if np.isnan(res.flags[p, v])
                                                        else round(float(res.flags[p, v]), 4)}
                                   for v in range(len(fr.cameras))},
                         **({"box": np.round(boxes[p], 4).tolist()} if boxes is not None else {})}
                        for p, pid in enumerate(ids)]}


def _compared(fr, fp) -> tuple[np.ndarray, np.ndarray]:
    """(estimated, provided) 2D poses of the persons both have, stacked (0 rows when none)."""
    pos = {int(pid): k for k, pid in enumerate(fr.person_ids)}
    rows = [(fp.result.det2d[p], fr.det2d[pos[int(pid)]]) for p, pid in enumerate(fp.person_ids) if int(pid) in pos]
    shape = (0, len(fr.cameras), 15, 3)
    return (np.stack([a for a, _ in rows]) if rows else np.zeros(shape),
            np.stack([b for _, b in rows]) if rows else np.zeros(shape))


def _print_comparison(root, c: dict) -> None:
    if not c["views"]:
        raise UserError(f"{root}: --compare-provided: the folder provides no 2D poses for the estimated persons")
    print(f"pose2d_compared_views: {c['views']} ({c['views_dropped']} dropped by the estimator)")
    print(f"pose2d_mean_px_vs_provided: {c['mean_px']:.2f}")
    print(f"pose2d_pck10_vs_provided: {c['pck10']:.3f}")


def _pooled(comparisons: list[dict]) -> dict:
    """compare_2d's figures over several frames, weighted by their joint counts."""
    joints = sum(c["joints"] for c in comparisons)
    ref = sum(c["reference_joints"] for c in comparisons)
    return {"mean_px": sum(c["mean_px"] * c["joints"] for c in comparisons if c["joints"]) / joints if joints else float("nan"),
            "pck10": sum(c["pck10"] * c["reference_joints"] for c in comparisons if c["reference_joints"]) / ref
            if ref else float("nan"),
            "joints": joints, "reference_joints": ref, "views": sum(c["views"] for c in comparisons),
            "views_dropped": sum(c["views_dropped"] for c in comparisons)}


def _sequence(args, root: Path, out: Path, est) -> None:
    """--frames: every frame's poses into OUT, its summary into OUT/pose2d_frames/<frame>.json once
    they are written (so a rerun keeps the frames done with the same settings and estimates the
    rest), then OUT/pose2d_summary.json over them all. Documented fallback: a frame without any
    image, or (persons from the detector) without a point cloud, is skipped and listed in the
    summary (`frames_skipped`, with the reason), not written, so a rerun tries it again."""
    from pipeline.cli import select_frames
    from pipeline.io.licampose import LiCamPoseFolder
    from pipeline.pose2d import licampose as lio
    from pipeline.pose2d.compare import compare_2d
    from pipeline.pose2d.model import MODEL_SHA256
    from sim.atomic import json_text
    from sim.typed_config import first_difference

    folder = LiCamPoseFolder(root, args.calibration)
    frames = select_frames(args.frames, folder.frames, root)
    settings = {"dir": str(root), "model_sha256": MODEL_SHA256, "passes": args.passes, "persons": args.persons,
                "detector_checkpoint": args.detector_checkpoint, "mask": not args.no_mask,
                "flag_threshold": args.flag_threshold, "left_right": not args.no_left_right,
                "calibration": args.calibration}
    entries, skipped, kept, written = [], {}, 0, 0
    for t in frames:
        path = out / "pose2d_frames" / f"{t:06d}.json"
        if path.is_file():
            try:
                entry = json.loads(path.read_text())
            except (OSError, UnicodeDecodeError, ValueError):
                entry = None           # written atomically, so damaged since: the frame is estimated again
            if isinstance(entry, dict):
                diff = first_difference(entry.get("settings"), settings)
                if diff:
                    raise UserError(f"{path}: written with other settings ({diff[0]} = {diff[1]!r}, this run "
                                    f"{diff[2]!r}); give another --out or remove that folder")
                entries.append(entry)
                kept += 1
                continue
        fr = folder.load(t)
        persons = args.persons or ("clouds" if any(len(p) for p in fr.person_points) else "detect")
        if all(im is None for im in fr.image_paths):
            skipped[t] = "no image in any view"
            continue
        if persons == "detect" and not len(fr.points):
            skipped[t] = "no point cloud to detect persons in"
            continue
        fp = lio.estimate_folder(root, fr, est, persons=args.persons, detector_checkpoint=args.detector_checkpoint,
                                 mask=not args.no_mask, flag_threshold=args.flag_threshold,
                                 left_right=not args.no_left_right)
        written += len(lio.write_poses(out, fr, fp.result.det2d, fp.person_ids))
        entry = _frame_summary(fr, fp)
        if args.compare_provided:
            entry["compared"] = compare_2d(*_compared(fr, fp))
        entry["settings"] = settings
        write_text_atomic(path, json_text(entry, indent=1))
        entries.append(json.loads(json_text(entry)))       # as a rerun reads it back
    summary = {"dir": str(root), "estimator": est.name, "frames": [e["frame"] for e in entries],
               "frames_skipped": {str(t): why for t, why in skipped.items()}, "settings": settings,
               "persons": sum(len(e["persons"]) for e in entries), "per_frame": str(out / "pose2d_frames")}
    write_text_atomic(out / "pose2d_summary.json", json_text(summary, indent=1))
    views = [v["status"] for e in entries for p in e["persons"] for v in p["views"].values()]
    print(f"{len(entries)} of {len(frames)} frames ({kept} kept from an earlier run), {summary['persons']} persons, "
          f"{sum(s.startswith('ok') for s in views)} of {len(views)} person-views estimated; "
          f"{written} poses written to {out}")
    if skipped:
        print(f"note: {len(skipped)} frames skipped ({'; '.join(sorted(set(skipped.values())))}): "
              f"{sorted(skipped)[:10]}{' ...' if len(skipped) > 10 else ''}", file=sys.stderr)
    if args.compare_provided:
        _print_comparison(root, _pooled([e["compared"] for e in entries if "compared" in e]))


@cli_entry
def main(argv=None) -> None:
    from pipeline.cli import check_outside
    from pipeline.io.licampose import load_licampose
    from pipeline.pose2d import licampose as lio
    from pipeline.pose2d.compare import compare_2d
    from pipeline.pose2d.estimator import BlazePoseEstimator

    ap = argparse.ArgumentParser(prog="python -m pipeline.pose2d", description=__doc__.splitlines()[0],
                                 epilog="See docs/pose.md, section '2D poses from images'.")
    ap.add_argument("dir", help="folder in the LiCamPose BasketBall / BasketBallSync layout")
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--frame", type=int, default=0)
    which.add_argument("--frames", default=None,
                       help="a sequence: 'all', or e.g. 0-99 or 0,5,7 (resumable; see the module docstring)")
    ap.add_argument("--calibration", default=None, help="calibration.json (BasketBall; default: found)")
    ap.add_argument("--out", default=None, help="output folder (default data/pose2d/<DIR name>)")
    ap.add_argument("--persons", choices=["clouds", "detect"], default=None,
                    help="where persons come from (default: clouds when the folder has points_ped/)")
    ap.add_argument("--detector-checkpoint", default=None,
                    help="PointPillars weights for --persons detect (default: the clustering baseline)")
    ap.add_argument("--model", default=None, help="BlazePose .tflite (default: the one set-up installed)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--passes", type=int, default=2, help="crops per estimate (2: BlazePose's own re-crop)")
    ap.add_argument("--flag-threshold", type=float, default=0.5)
    ap.add_argument("--no-mask", action="store_true", help="do not paint over neighbours in crowded crops")
    ap.add_argument("--no-left-right", action="store_true",
                    help="keep each view's left/right labels even when the other views disagree")
    ap.add_argument("--compare-provided", action="store_true")
    ap.add_argument("--triangulate", action="store_true")
    args = ap.parse_args(argv)

    root = Path(args.dir)
    out = Path(args.out) if args.out else Path("data/pose2d") / root.resolve().name
    if out.resolve() == root.resolve():
        raise UserError(f"--out {out}: is the input folder; its provided 2D poses would be overwritten")
    check_outside(out, root, "--out")    # written poses inside it would be read back as the folder's own
    if args.frames is not None:
        from pipeline.cli import check_output_folder

        if args.triangulate:
            raise UserError("--triangulate: a check of one frame; give --frame, not --frames")
        check_output_folder(out, "--out")
        _sequence(args, root, out, BlazePoseEstimator(args.model, num_threads=args.threads, passes=args.passes))
        return
    try:
        fr = load_licampose(root, args.frame, args.calibration)
    except UserError:
        raise
    except (ValueError, OSError) as e:  # the importer's messages name the file already
        raise UserError(str(e)) from None
    est = BlazePoseEstimator(args.model, num_threads=args.threads, passes=args.passes)
    fp = lio.estimate_folder(root, fr, est, persons=args.persons, detector_checkpoint=args.detector_checkpoint,
                             mask=not args.no_mask, flag_threshold=args.flag_threshold,
                             left_right=not args.no_left_right)
    res, ids, mode = fp.result, fp.person_ids, fp.persons_from
    written = lio.write_poses(out, fr, res.det2d, ids)
    summary = {"dir": str(root), "frame": args.frame, "estimator": est.name, "persons_from": mode,
               "persons": _frame_summary(fr, fp)["persons"]}
    write_text_atomic(out / "pose2d_summary.json", json.dumps(summary, indent=1) + "\n")
    print(f"{len(ids)} persons ({mode}), {len(written)} person-view poses written to {out}")
    for p, pid in enumerate(ids):
        kept = sum(s.startswith("ok") for s in res.status[p])
        line = f"person {int(pid)}: {kept}/{len(fr.cameras)} views"
        dropped = [f"{fr.cameras[v].name}: {s}" for v, s in enumerate(res.status[p]) if not s.startswith("ok")]
        print(line + (f" (dropped {'; '.join(dropped)})" if dropped else ""))
        if res.notes[p]:
            print(f"  note: {res.notes[p]}")
        for c in res.corrections[p]:
            print(f"  corrected {c}")
    print(f"pose2d_ms_per_person_view: {1000 * res.seconds_per_person_view:.1f}")
    if args.triangulate:
        from pipeline.baselines.dlt import triangulate_joints
        from sim.skeleton import BONES15

        for p, pid in enumerate(ids):
            X = triangulate_joints(fr.cameras, res.det2d[p])
            bones = np.array([np.linalg.norm(X[a] - X[b]) for a, b in BONES15])
            fin = bones[np.isfinite(bones)]
            rng_txt = f"{fin.min():.3f}..{fin.max():.3f} m" if len(fin) else "none"
            print(f"person {int(pid)}: DLT bones {len(fin)}/{len(BONES15)} finite, {rng_txt}")
    if args.compare_provided:
        est_rows, ref_rows = _compared(fr, fp)
        if not len(ref_rows) or not (np.nan_to_num(ref_rows[..., 2]) > 0).any():
            raise UserError(f"{root}: --compare-provided: the folder provides no 2D poses for the estimated persons")
        _print_comparison(root, compare_2d(est_rows, ref_rows))


if __name__ == "__main__":
    main()
