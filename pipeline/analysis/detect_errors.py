"""Where detection AP is lost: box errors of matched detections and oracle AP.

    python -m pipeline.analysis.detect_errors --data data/sim/train --checkpoint data/detect/pointpillars.pt

Runs the detector on every frame of a labelled dataset, matches detections to ground-truth boxes
(bird's-eye centre distance, `pipeline.detect.track.match_boxes`) and prints
- AP as is, then AP with some box fields of each matched detection replaced by the ground truth's
  ("oracle" rows: yaw; l, w; l, w, yaw; x, y; z, h): the AP a perfect estimate of those fields
  would reach, i.e. which part of the box limits AP70;
- mean absolute and signed errors of the matched boxes (score >= --score), yaw modulo pi;
- when the checkpoint holds the second-stage box refiner: AP without it and with 1 or 2 views
  and 1-3 passes (`detect.refiner.views`, `detect.refiner.passes`), the measurement behind its
  settings.
Use the train split for decisions (tuning on the test split would leak); docs/detection.md.
"""
from __future__ import annotations

import argparse

import numpy as np

from pipeline.detect.evaluate import evaluate_detections
from pipeline.detect.track import match_boxes
from sim.errors import UserError, cli_entry

ORACLES = {"yaw": [6], "l,w": [3, 4], "l,w,yaw": [3, 4, 6], "x,y": [0, 1], "z,h": [2, 5]}


def detect_all(dataset, detector) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(detected boxes, scores, ground-truth boxes) per frame."""
    from pipeline.detect.train import frame_arrays

    out = []
    for i in range(len(dataset)):
        points, intensity, gt = frame_arrays(dataset.frame(i, labels=True), name=f"frame {i}")
        det = detector(points, intensity)
        out.append((np.asarray(det.boxes, np.float64).reshape(-1, 7), np.asarray(det.scores), gt))
    return out


def oracle_ap(frames, fields=(), match_m: float = 0.5) -> dict[str, float]:
    """AP (percent) after replacing `fields` (box column indices) of matched detections by the
    ground truth's."""
    dets, gts = [], []
    for boxes, scores, gt in frames:
        boxes = boxes.copy()
        for d, g in match_boxes(boxes, gt, match_m) if list(fields) else []:
            boxes[d, list(fields)] = gt[g, list(fields)]
        dets.append((boxes, scores))
        gts.append(gt)
    return {k: round(r.ap, 1) for k, r in evaluate_detections(dets, gts).items()}


def box_errors(frames, min_score: float = 0.3, match_m: float = 0.5) -> dict[str, float]:
    """Mean |error| and mean signed error of matched detections (m; yaw in degrees, modulo pi)."""
    rows = []
    for boxes, scores, gt in frames:
        keep = scores >= min_score
        for d, g in match_boxes(boxes[keep], gt, match_m):
            b, t = boxes[keep][d], gt[g]
            dyaw = (b[6] - t[6] + np.pi / 2) % np.pi - np.pi / 2
            rows.append([np.hypot(*(b[:2] - t[:2])), *(b[2:6] - t[2:6]), np.degrees(dyaw)])
    if not rows:
        return {"matched": 0}
    e = np.array(rows)
    names = ["xy", "z", "l", "w", "h", "yaw_deg"]
    out = {"matched": len(e)}
    out.update({f"abs_{n}": round(float(v), 3) for n, v in zip(names, np.abs(e).mean(0))})
    out.update({f"bias_{n}": round(float(v), 3) for n, v in zip(names[1:5], e[:, 1:5].mean(0))})
    return out


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.detect_errors", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="a labelled dataset directory (sim.dataset)")
    ap.add_argument("--checkpoint", required=True, help="PointPillars checkpoint")
    ap.add_argument("--score", type=float, default=0.3, help="score threshold for the error means")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    import torch

    from pipeline.detect import load_detector
    from sim.dataset import SimDataset

    if args.threads < 1:
        raise UserError(f"--threads: must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    detector = load_detector(args.checkpoint, score_threshold=0.05)   # before reading any data
    dataset = SimDataset(args.data)
    frames = detect_all(dataset, detector)
    print(f"as is: {oracle_ap(frames)}")
    if detector.refiner is not None:
        off = load_detector(args.checkpoint, score_threshold=0.05, refiner={"enabled": False})
        print(f"without the box refiner: {oracle_ap(detect_all(dataset, off))}")
        for views in (1, 2):
            for passes in (1, 2, 3):
                again = load_detector(args.checkpoint, score_threshold=0.05,
                                      refiner={"passes": passes, "views": views})
                print(f"box refiner, {views} view(s), {passes} pass(es): {oracle_ap(detect_all(dataset, again))}")
    for name, fields in ORACLES.items():
        print(f"oracle {name}: {oracle_ap(frames, fields)}")
    print(f"errors: {box_errors(frames, args.score)}")


if __name__ == "__main__":
    main()
