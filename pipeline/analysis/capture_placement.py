"""Where to place a captured person's cube: on its bare per-person cloud, or on the scene's points
in the box around that cloud. Measured on a labelled simulated split read back through the
LiCamPose importer, as a user's own capture would be:

    python -m pipeline.analysis.capture_placement --dataset data/sim/target_test
        --checkpoint data/pose/fused.pt [--frames 0-19] [--tta-views 8] [--out metrics/capture_placement.json]

The split is exported to the BasketBall layout (pipeline.io.licampose_export, in a temporary
folder) and each frame is read back with pipeline.io.licampose.LiCamPoseFolder, so the persons,
clouds, 2D poses and cameras are exactly what the capture commands (pipeline.pose.infer
--licampose, pipeline.captures) see. Every exported person with a cloud and 2D poses in two views
is then estimated twice by the one sample builder (sim.persons.build_person_samples):
- `clouds`: the cube holds the person's own cloud (the simulator's point labels: no floor, no
  neighbour's points);
- `cloud_boxes`: the cube holds the scene cloud's points in the box around the person's cloud,
  enlarged by `--enlarge` (the floor under it and any neighbour included), as a detector's box
  crops them in training and in the study's evaluation.
Prints and writes the MPJPE / PA-MPJPE (mm) of both against the split's 3D labels (read from the
simulated dataset, never from the exported folder). Why: a network trained on box crops meets the
bare clouds out of distribution; the adaptation measured it (docs/adapt.md, "Your own captures"),
this measures it for inference (docs/pose.md, "Inference on your own captures").
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry

PLACEMENTS = ("clouds", "cloud_boxes")


def placement_samples(fr, det2d, placement: str, enlarge: float = 0.2) -> list:
    """The samples of one imported LiCamPose frame's persons that have a cloud (person_id kept)."""
    from pipeline.pose.infer import person_samples

    keep = [k for k, c in enumerate(fr.person_points) if len(c)]
    if not keep:
        return []
    samples, _ = person_samples(fr.points, fr.cameras, det2d[keep],
                                person_points=[fr.person_points[k] for k in keep],
                                person_ids=fr.person_ids[keep], enlarge=enlarge,
                                crop_scene=placement == "cloud_boxes")
    return [s for s in samples if s is not None]


def measure(dataset, checkpoint, frames=None, tta_views: int = 8, enlarge: float = 0.2) -> dict:
    from pipeline.io.licampose import LiCamPoseFolder
    from pipeline.io.licampose_export import export
    from pipeline.metrics import pose_report
    from pipeline.pose.predict import predict
    from pipeline.pose.train import load_estimator
    from sim.dataset import SimDataset

    est = load_estimator(checkpoint)
    ds = SimDataset(dataset)
    frames = list(range(len(ds))) if frames is None else list(frames)
    out = {"dataset": str(dataset), "checkpoint": str(checkpoint), "frames": len(frames),
           "tta_views": tta_views, "enlarge": enlarge}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "capture"
        export(dataset, root, frames)
        per = {p: ([], []) for p in PLACEMENTS}     # placement -> (samples, labels)
        folder = LiCamPoseFolder(root)
        for i in frames:
            fr = folder.load(i)
            truth = ds.frame(i, labels=True)
            label = {int(pid) + 1: j for pid, j in zip(truth.person_ids, truth.joints15)}   # exported id = id + 1
            for p in PLACEMENTS:
                for s in placement_samples(fr, fr.det2d, p, enlarge):
                    if (s.det2d[..., 2] > 0).any(-1).sum() >= 2 and s.person_id in label:
                        per[p][0].append(s)
                        per[p][1].append(label[s.person_id])
    for p, (samples, labels) in per.items():
        joints, _ = predict(est, samples, tta_views=tta_views)
        rep = pose_report(joints, np.stack(labels))
        out[p] = {"persons": len(samples), "mpjpe": round(rep["mpjpe"], 2), "pa_mpjpe": round(rep["pa_mpjpe"], 2),
                  "mean_points": round(float(np.mean([len(s.points) for s in samples])), 1)}
    return out


@cli_entry
def main(argv=None):
    from pipeline.cli import parse_frames

    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.capture_placement", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True, help="a labelled simulated split, e.g. data/sim/target_test")
    ap.add_argument("--checkpoint", required=True, help="a pose checkpoint, e.g. data/pose/fused.pt")
    ap.add_argument("--frames", default=None, help="e.g. 0-19 (default: all)")
    ap.add_argument("--tta-views", type=int, default=8)
    ap.add_argument("--enlarge", type=float, default=0.2, help="box enlargement (m), as pose.crop_enlarge")
    ap.add_argument("--out", default=None, help="write the figures as JSON here")
    args = ap.parse_args(argv)
    if args.tta_views < 1:
        raise UserError(f"--tta-views: must be >= 1, got {args.tta_views}")
    for name, path in (("--dataset", args.dataset), ("--checkpoint", args.checkpoint)):
        if not Path(path).exists():
            raise UserError(f"{name} {path}: not found")
    res = measure(args.dataset, args.checkpoint, parse_frames(args.frames), args.tta_views, args.enlarge)
    for p in PLACEMENTS:
        r = res[p]
        print(f"{p}: {r['persons']} persons, {r['mean_points']} points each, MPJPE {r['mpjpe']:.1f} mm, "
              f"PA-MPJPE {r['pa_mpjpe']:.1f} mm")
    if args.out:
        write_json_atomic(args.out, res)


if __name__ == "__main__":
    main()
