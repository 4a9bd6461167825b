"""What the label-free test path costs: the target test persons as evaluate_target builds them
(detector boxes linked to the unordered 2D detections, each sample scored as the person its links
show) against the pose stage's evaluation (the same detector's boxes matched to labelled persons
by box centre, each with that person's own 2D detections).

    python -m pipeline.analysis.label_free_crops --params params.yaml [--run NAME] [--variant fused]

Pairs the two sample sets by frame and label, then for each pair compares the cube centre and the
2D detections, and predicts both (one view, the `variant` checkpoint of pose.out_dir, after
pose_runs.NAME when --run is given). Prints and writes (--out) the persons of each set, the pairs,
how many pairs differ in their cube centre (> 1 cm) or in their 2D detections (> 1 px), and the
one-view MPJPE (mm) of both sets over the pairs, over the pairs whose cube centres differ, and
the rest. Why: two persons side by side whose boxes the association swaps (consistently in every
view, so no link counts as wrong) are each scored in the other's cube. docs/adapt.md, "Where the
label-free test lost: swapped neighbours".
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry


def _errors(joints, samples) -> np.ndarray:
    gt = np.stack([s.joints15 for s in samples])
    return 1000 * np.nanmean(np.linalg.norm(joints - gt, axis=-1), axis=-1)


def run(params: str, run_name: str | None = None, variant: str = "fused") -> dict:
    from pipeline.adapt.stage import _detector, _open, load_configs, test_samples
    from pipeline.pose.predict import predict_many
    from pipeline.pose.stage import detected_samples
    from pipeline.pose.train import load_estimator
    from pipeline.threads import torch_threads

    pose, cfg = load_configs(params, run=run_name)
    checkpoint = Path(pose.out_dir) / f"{variant}.pt"
    if not checkpoint.is_file():
        raise UserError(f"{checkpoint}: checkpoint not found (run the pose pretrain stage)")
    with torch_threads(pose.torch_threads):
        det, source = _detector(pose)
        ds = _open(cfg.test_data, "test_data")
        label_free, _ = test_samples(ds, det, pose, cfg)
        by_centre, _ = detected_samples(ds, det, cfg.max_test_persons, pose.train.seed + 1, pose.crop_enlarge,
                                        pose.detector_match_m, "label_free_crops")
        pairs = []
        for s in label_free:
            same = [t for t in by_centre if int(t.frame_index) == int(s.frame_index)
                    and np.nanmax(np.abs(np.asarray(t.joints15, np.float64) - s.joints15)) < 1e-4]
            if same:
                pairs.append((s, same[0]))
        if not pairs:
            raise UserError(f"{cfg.test_data}: no person is in both test sets")
        centre = np.array([np.linalg.norm(np.asarray(a.center, np.float64) - np.asarray(b.center, np.float64))
                           for a, b in pairs])
        det2d = np.array([np.nanmax(np.abs(np.nan_to_num(a.det2d[..., :2], nan=-1.0)
                                           - np.nan_to_num(b.det2d[..., :2], nan=-1.0))) for a, b in pairs])
        est = load_estimator(checkpoint)
        ea = _errors(predict_many({"m": est}, [a for a, _ in pairs])["m"][0], [a for a, _ in pairs])
        eb = _errors(predict_many({"m": est}, [b for _, b in pairs])["m"][0], [b for _, b in pairs])
    moved = centre > 0.01
    mean = lambda e, m: round(float(e[m].mean()), 2) if m.any() else None   # noqa: E731
    return {"checkpoint": str(checkpoint), "test_data": cfg.test_data, "crops": source,
            "label_free_persons": len(label_free), "box_centre_persons": len(by_centre), "pairs": len(pairs),
            "pairs_cube_centre_differs": int(moved.sum()),
            "cube_centre_shift_m": [round(float(c), 3) for c in centre[moved]],
            "pairs_det2d_differs": int((det2d > 1.0).sum()),
            "mpjpe_one_view": {"label_free": round(float(ea.mean()), 2), "box_centre": round(float(eb.mean()), 2),
                               "label_free_where_centre_differs": mean(ea, moved),
                               "box_centre_where_centre_differs": mean(eb, moved),
                               "label_free_elsewhere": mean(ea, ~moved), "box_centre_elsewhere": mean(eb, ~moved)}}


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.label_free_crops", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--run", default=None, help="pose_runs.NAME over the pose section (as the stages' --run)")
    ap.add_argument("--variant", default="fused", choices=["fused", "camera_only"])
    ap.add_argument("--out", default="metrics/label_free_crops.json")
    a = ap.parse_args(argv)
    result = run(a.params, a.run, a.variant)
    write_json_atomic(a.out, result)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
