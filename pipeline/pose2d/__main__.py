"""Estimate 2D poses for every person and view of a LiCamPose folder's frame.

    python -m pipeline.pose2d DIR [--frame 0] [--out OUT] [--persons clouds|detect]
                                  [--compare-provided] [--triangulate]

Persons come from the folder's per-person clouds (points_ped/, `--persons clouds`, the default
when present) or from the detector run on the scene cloud (`--persons detect`: the clustering
baseline, or PointPillars with `--detector-checkpoint`). The poses are written to OUT (default
data/pose2d/<DIR name>) in the folder's own layout, plus OUT/pose2d_summary.json (per person and
view: kept or why dropped, pose flag). `--compare-provided` prints
`pose2d_mean_px_vs_provided: X` and `pose2d_pck10_vs_provided: Y` against the folder's own 2D
poses; `--triangulate` DLT-triangulates the estimated 2D over the views and prints each person's bone
length range (a rough check needing no pose network: one wrong limb in one view moves a plain
DLT far).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim.atomic import write_text_atomic
from sim.errors import UserError, cli_entry


@cli_entry
def main(argv=None) -> None:
    from pipeline.io.licampose import load_licampose
    from pipeline.pose2d import licampose as lio
    from pipeline.pose2d.compare import compare_2d
    from pipeline.pose2d.estimator import BlazePoseEstimator

    ap = argparse.ArgumentParser(prog="python -m pipeline.pose2d", description=__doc__.splitlines()[0],
                                 epilog="See docs/pose.md, section '2D poses from images'.")
    ap.add_argument("dir", help="folder in the LiCamPose BasketBall / BasketBallSync layout")
    ap.add_argument("--frame", type=int, default=0)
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
    try:
        fr = load_licampose(root, args.frame, args.calibration)
    except UserError:
        raise
    except (ValueError, OSError) as e:  # the importer's messages name the file already
        raise UserError(str(e)) from None
    out = Path(args.out) if args.out else Path("data/pose2d") / root.resolve().name
    if out.resolve() == root.resolve():
        raise UserError(f"--out {out}: is the input folder; its provided 2D poses would be overwritten")
    est = BlazePoseEstimator(args.model, num_threads=args.threads, passes=args.passes)
    fp = lio.estimate_folder(root, fr, est, persons=args.persons, detector_checkpoint=args.detector_checkpoint,
                             mask=not args.no_mask, flag_threshold=args.flag_threshold,
                             left_right=not args.no_left_right)
    res, ids, boxes, mode = fp.result, fp.person_ids, fp.boxes, fp.persons_from
    written = lio.write_poses(out, fr, res.det2d, ids)
    summary = {"dir": str(root), "frame": args.frame, "estimator": est.name, "persons_from": mode,
               "persons": [{"person_id": int(pid), "note": res.notes[p], "corrections": res.corrections[p],
                            "views": {fr.cameras[v].name: {"status": res.status[p][v],
                                                           "flag": None if np.isnan(res.flags[p, v])
                                                           else round(float(res.flags[p, v]), 4)}
                                      for v in range(len(fr.cameras))},
                            **({"box": np.round(boxes[p], 4).tolist()} if boxes is not None else {})}
                           for p, pid in enumerate(ids)]}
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
        pos = {int(pid): k for k, pid in enumerate(fr.person_ids)}
        est_rows, ref_rows = [], []
        for p, pid in enumerate(ids):
            if int(pid) in pos:
                est_rows.append(res.det2d[p])
                ref_rows.append(fr.det2d[pos[int(pid)]])
        if not ref_rows or not (np.nan_to_num(np.stack(ref_rows)[..., 2]) > 0).any():
            raise UserError(f"{root}: --compare-provided: the folder provides no 2D poses for the estimated persons")
        c = compare_2d(np.stack(est_rows), np.stack(ref_rows))
        print(f"pose2d_compared_views: {c['views']} ({c['views_dropped']} dropped by the estimator)")
        print(f"pose2d_mean_px_vs_provided: {c['mean_px']:.2f}")
        print(f"pose2d_pck10_vs_provided: {c['pck10']:.3f}")


if __name__ == "__main__":
    main()
