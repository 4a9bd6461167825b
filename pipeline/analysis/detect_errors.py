"""Where detection AP is lost: box errors of matched detections and oracle AP.

    python -m pipeline.analysis.detect_errors --data data/sim/train --checkpoint data/detect/pointpillars.pt
    python -m pipeline.analysis.detect_errors --data data/sim_detect_rigs/* --quick \
           --checkpoint data/detect_multirig/pointpillars.pt          # one block per rig

Several --data folders (e.g. one sequence per rig) are analysed one after another, each on its
own, then pooled ("all"); --quick skips the views x passes grid; --json writes every row.

Runs the detector on every frame of a labelled dataset, matches detections to ground-truth boxes
(bird's-eye centre distance, `pipeline.detect.track.match_boxes`) and prints
- AP as is, then AP with some box fields of each matched detection replaced by the ground truth's
  ("oracle" rows: yaw; l, w; l, w, yaw; x, y; z, h): the AP a perfect estimate of those fields
  would reach, i.e. which part of the box limits AP70;
- mean absolute and signed errors of the matched boxes (score >= --score), yaw modulo pi;
- the same errors of the boxes before the second stage (refiner off) and of the boxes straight
  from the network (no point refinement either), so a bias is traced to the stage that adds it;
- the ground: the estimated floor under each person minus the bottom of the person's true box
  (a rig whose walls or clutter tilt or lift the fitted plane shows up here, in every height);
  and how many true boxes lie outside the detector's x/y range (never detectable);
- when the checkpoint holds the second-stage box refiner: AP without it and with 1 or 2 views
  and 1-3 passes (`detect.refiner.views`, `detect.refiner.passes`), the measurement behind its
  settings.
Use the train split for decisions (tuning on the test split would leak); docs/detection.md.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pipeline.detect.evaluate import evaluate_detections
from pipeline.detect.track import match_boxes
from sim.errors import UserError, cli_entry

ORACLES = {"yaw": [6], "l,w": [3, 4], "l,w,yaw": [3, 4, 6], "x,y": [0, 1], "z,h": [2, 5]}


def load_frames(dataset) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(points, intensity, ground-truth boxes) of every frame, read once for all detector runs."""
    from pipeline.detect.train import frame_arrays

    return [frame_arrays(dataset.frame(i, labels=True), name=f"frame {i}") for i in range(len(dataset))]


def detect_all(dataset, detector) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(detected boxes, scores, ground-truth boxes) per frame; `dataset`: a SimDataset-like object
    or the list `load_frames` returns."""
    arrays = dataset if isinstance(dataset, list) else load_frames(dataset)
    out = []
    for points, intensity, gt in arrays:
        det = detector(points, intensity)
        out.append((np.asarray(det.boxes, np.float64).reshape(-1, 7), np.asarray(det.scores), gt))
    return out


def ground_errors(arrays, cfg) -> dict[str, float]:
    """The fitted floor (the detectors' `estimate_ground`, the detector's settings) under each true
    box minus that box's bottom (m), and the true boxes outside cfg's x/y range."""
    from pipeline.detect.ground import estimate_ground

    rows, outside = [], 0
    for points, _, gt in arrays:
        if not len(gt):
            continue
        ground = estimate_ground(points, iterations=cfg.ground_ransac_iters,
                                 threshold=cfg.ground_ransac_threshold, seed=cfg.seed)
        rows.append(ground.z_at(gt[:, 0], gt[:, 1]) - (gt[:, 2] - gt[:, 5] / 2))
        outside += int((~((gt[:, 0] >= cfg.x_range[0]) & (gt[:, 0] < cfg.x_range[1])
                          & (gt[:, 1] >= cfg.y_range[0]) & (gt[:, 1] < cfg.y_range[1]))).sum())
    e = np.concatenate(rows) if rows else np.zeros(0)
    return {"persons": len(e), "ground_bias": round(float(e.mean()), 3) if len(e) else 0.0,
            "ground_abs": round(float(np.abs(e).mean()), 3) if len(e) else 0.0,
            "outside_range": outside}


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


def load_overrides(sets) -> dict:
    """load_detector overrides from "key=value" strings (a dotted key of the detect section, e.g.
    refiner.crop_top=0.3; a YAML value): inference settings only, as load_detector allows."""
    import yaml

    out: dict = {}
    for item in sets:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UserError(f"--set {item!r}: expected KEY=VALUE")
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = yaml.safe_load(value)
    return out


def analyse(arrays, checkpoint, *, quick: bool = False, min_score: float = 0.3,
            overrides: dict | None = None) -> dict:
    """Every row of the report for one labelled sequence (`load_frames`' list) and a checkpoint:
    AP as is / before the refiner / straight from the network, the oracle rows, box errors at each
    of those stages, the ground rows, and (not `quick`) the refiner's views x passes grid. Also
    returns the per-frame detections under "_frames" (for pooling over sequences)."""
    from pipeline.detect import load_detector

    overrides = overrides or {}

    def load(**more):
        merged = dict(overrides)
        for key, value in more.items():
            merged[key] = {**merged.get(key, {}), **value} if isinstance(value, dict) else value
        return load_detector(checkpoint, score_threshold=0.05, **merged)

    detector = load()
    frames = detect_all(arrays, detector)
    out: dict = {"frames": len(arrays), "as_is": oracle_ap(frames)}
    stages = {"as_is": frames}
    if detector.refiner is not None:
        off = detect_all(arrays, load(refiner={"enabled": False}))
        out["without_refiner"] = oracle_ap(off)
        stages["without_refiner"] = off
    raw = detect_all(arrays, load(refine_boxes=False, refiner={"enabled": False}))
    out["network_only"] = oracle_ap(raw)
    stages["network_only"] = raw
    if detector.refiner is not None and not quick:
        for views in (1, 2):
            for passes in (1, 2, 3):
                again = load(refiner={"passes": passes, "views": views})
                out[f"refiner_{views}v_{passes}p"] = oracle_ap(detect_all(arrays, again))
    for name, fields in ORACLES.items():
        out[f"oracle {name}"] = oracle_ap(frames, fields)
    for name, found in stages.items():
        out[f"errors {name}"] = box_errors(found, min_score)
    out["ground"] = ground_errors(arrays, detector.cfg)
    out["_frames"] = stages
    return out


def print_report(name: str, report: dict) -> None:
    print(f"== {name} ({report['frames']} frames)")
    for key, value in report.items():
        if key not in ("frames", "_frames"):
            print(f"{key}: {value}")


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.detect_errors", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, nargs="+", help="labelled dataset directories (sim.dataset)")
    ap.add_argument("--checkpoint", required=True, help="PointPillars checkpoint")
    ap.add_argument("--score", type=float, default=0.3, help="score threshold for the error means")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="skip the refiner's views x passes grid")
    ap.add_argument("--json", help="also write every row to this JSON file")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an inference setting for every run, e.g. refiner.crop_top=0.3")
    args = ap.parse_args(argv)
    import torch

    from pipeline.detect import load_detector
    from sim.atomic import write_json_atomic
    from sim.dataset import SimDataset

    if args.threads < 1:
        raise UserError(f"--threads: must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    overrides = load_overrides(args.set)
    load_detector(args.checkpoint, **overrides)    # a bad checkpoint or setting fails before any data is read
    reports, pooled = {}, {}
    for path in args.data:
        report = analyse(load_frames(SimDataset(path)), args.checkpoint, quick=args.quick, min_score=args.score,
                         overrides=overrides)
        name = Path(path).name
        print_report(name, report)
        for stage, found in report.pop("_frames").items():
            pooled.setdefault(stage, []).extend(found)
        reports[name] = report
    if len(args.data) > 1:
        reports["all"] = {f"{stage}": oracle_ap(found) for stage, found in pooled.items()}
        reports["all"].update({f"errors {stage}": box_errors(found, args.score) for stage, found in pooled.items()})
        reports["all"].update({f"oracle {n}": oracle_ap(pooled["as_is"], f) for n, f in ORACLES.items()})
        print("== all (pooled)")
        for key, value in reports["all"].items():
            print(f"{key}: {value}")
    if args.json:
        write_json_atomic(args.json, reports)


if __name__ == "__main__":
    main()
