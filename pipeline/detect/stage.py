"""DVC stage entry points for detection (they read params.yaml, never compose Hydra themselves):

    python -m pipeline.detect.stage train --params params.yaml     # -> data/detect/pointpillars.pt
    python -m pipeline.detect.stage eval  --params params.yaml     # -> metrics/detect.json, detect_pr.csv

Settings come from the `detect` section of params.yaml (DetectorConfig fields; absent = defaults).
Datasets are read through sim.dataset.SimDataset; tests inject another factory."""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from pipeline.cli import check_output_path
from sim.atomic import atomic_path, write_json_atomic
from sim.config import ConfigError
from sim.dataset import DatasetError
from sim.errors import UserError, cli_entry, one_line
from sim.typed_config import read_params

from .config import DetectorConfig
from .evaluate import evaluate_detections
from .track import Tracker, TrackerConfig, tracking_metrics
from .train import FINAL_NAME, frame_arrays, train_detector


def load_params(path, sets=()) -> DetectorConfig:
    """The `detect` section of a params file as a DetectorConfig; `sets`: "key=value" strings (a
    dotted key of the section, a YAML value) applied first, as the command lines' --set."""
    path = Path(path)
    params = read_params(path)   # a missing, unreadable or non-mapping file: one line naming it
    section = params.get("detect") or {}
    if not isinstance(section, dict):
        raise ConfigError(f"{path}: detect: must be a mapping of DetectorConfig fields")
    if sets:
        from sim.stage import apply_sets
        section = apply_sets(section, "detect", sets)
    try:
        return DetectorConfig.from_dict(section)
    except TypeError as err:      # a value of the wrong kind, e.g. a string for a range
        raise ConfigError(f"{path}: detect: {one_line(err)}") from None


AP_SCORE_THRESHOLD = 0.05


def _sim_dataset(path):
    from sim.dataset import SimDataset
    return SimDataset(path)


def run_train(cfg: DetectorConfig, train_dir, out_dir, *, dataset_factory: Callable = _sim_dataset,
              progress: bool = True, refiner_dir=None) -> Path:
    """Train on one split directory or a list of them (concatenated: several sequences);
    `refiner_dir` (one or several; None: the same): the box refiner's training sequences."""
    def read(where):
        dirs = [where] if isinstance(where, (str, Path)) else list(where)
        datasets = [dataset_factory(d) for d in dirs]
        return datasets[0] if len(datasets) == 1 else datasets

    frames = read(train_dir)
    refiner_frames = None if refiner_dir is None else read(refiner_dir)
    return train_detector(frames, cfg, out_dir, progress=progress, refiner_frames=refiner_frames)


def _thin(recall, precision, max_points: int = 200):
    if len(recall) <= max_points:
        return recall, precision
    keep = np.unique(np.linspace(0, len(recall) - 1, max_points).round().astype(int))
    return recall[keep], precision[keep]


def _tracking(detections, gt_tracks, times, cfg: DetectorConfig) -> dict:
    """Track the detections through the split (frames in index order) and score the ids."""
    tracker = Tracker(TrackerConfig())
    tracks = []
    for k, (boxes, scores) in enumerate(detections):
        dt = times[k] - times[k - 1] if k else 0.1
        keep = scores >= cfg.score_threshold
        tracks.append(tracker.update(boxes[keep], scores[keep], dt if dt > 0 else 0.1))
    m = tracking_metrics(gt_tracks, tracks)
    return {"MOTA": round(100 * m.mota, 3), "IDF1": round(100 * m.idf1, 3), "id_switches": m.id_switches}


def score_sequence(dataset, detectors: dict, cfg: DetectorConfig, name) -> tuple[dict, list]:
    """Run each detector (name -> callable, e.g. a sequence_detector wrapper made for this
    sequence) on every frame of `dataset` in index (time) order; returns ({name: AP, counts,
    latency, tracking}, PR rows). The one scoring path of `detect_eval` and `pipeline.detect.rigs`."""
    if len(dataset) == 0:
        raise DatasetError(f"{name}: the test split is empty")
    results, ground_truth, gt_tracks, times = {m: [] for m in detectors}, [], [], []
    seconds = {m: 0.0 for m in detectors}
    for i in range(len(dataset)):
        frame = dataset.frame(i, labels=True)
        points, intensity, boxes = frame_arrays(frame, name=f"{name} frame {i}")
        ground_truth.append(boxes)
        ids = getattr(frame, "person_ids", None)
        gt_tracks.append((boxes, np.arange(len(boxes)) if ids is None else np.asarray(ids)))
        times.append(float(getattr(frame, "time", i * 0.1)))
        for method, detector in detectors.items():
            start = time.perf_counter()
            det = detector(points, intensity)
            seconds[method] += time.perf_counter() - start
            results[method].append((det.boxes, det.scores))
    metrics, rows = {}, []
    for method in detectors:
        aps = evaluate_detections(results[method], ground_truth)
        metrics[method] = {key: round(r.ap, 3) for key, r in aps.items()}
        metrics[method]["num_gt"] = aps["AP50_3d"].num_gt
        metrics[method]["num_detections"] = aps["AP50_3d"].num_det
        metrics[method]["latency_ms"] = round(1000 * seconds[method] / len(dataset), 2)
        metrics[method].update(_tracking(results[method], gt_tracks, times, cfg))
        for key, r in aps.items():
            recall, precision = _thin(r.recall, r.precision)
            rows += [(method, r.iou_threshold, r.mode, float(a), float(b)) for a, b in zip(recall, precision)]
    return metrics, rows


def eval_detectors(cfg: DetectorConfig, checkpoint, methods=("pointpillars", "cluster")) -> dict:
    """The detectors `detect_eval` scores, by method name: PointPillars from `checkpoint` with the
    params' x/y range, the params' box support check (`detect.support`, an inference setting) and
    a low score threshold (AP ranks all detections; tracking applies cfg.score_threshold), the
    clustering baseline from `cfg`. A missing checkpoint is a UserError."""
    from dataclasses import asdict

    from . import make_detector
    detectors = {}
    for method in methods:
        if method == "pointpillars":
            if not Path(checkpoint).is_file():
                raise UserError(f"{checkpoint}: no trained detector (run the detect_train stage)")
            detectors[method] = make_detector(method, checkpoint=checkpoint, x_range=cfg.x_range,
                                              y_range=cfg.y_range, score_threshold=AP_SCORE_THRESHOLD,
                                              support=asdict(cfg.support))
        else:
            detectors[method] = make_detector(method, cfg)
    return detectors


def run_eval(cfg: DetectorConfig, test_dir, checkpoint, metrics_path, pr_path, *,
             dataset_factory: Callable = _sim_dataset, methods=("pointpillars", "cluster")) -> dict:
    """Evaluate each method on every frame of the test split, with the static-background model
    when `detect.background.enabled` (the split is one sequence); writes the metrics JSON and the
    PR CSV."""
    from . import covering, rig_area
    from .background import sequence_detector
    # first: a missing or unreadable checkpoint fails before any data is read
    detectors = eval_detectors(cfg, checkpoint, methods)
    dataset = dataset_factory(test_dir)
    area = rig_area(dataset)     # the grid covers the test rig's area (pipeline.detect.covering)
    metrics, rows = score_sequence(dataset, {m: sequence_detector(covering(d, area), cfg.background)
                                             for m, d in detectors.items()}, cfg, test_dir)
    metrics["num_frames"] = len(dataset)
    write_json_atomic(metrics_path, metrics)
    with atomic_path(pr_path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["method", "iou", "mode", "recall", "precision"])
        writer.writerows((m, f"{iou:.2f}", mode, f"{r:.6f}", f"{p:.6f}") for m, iou, mode, r, p in rows)
    return metrics


@cli_entry
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.detect.stage", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train", help="train PointPillars on the simulated train split")
    train.add_argument("--params", default="params.yaml")
    train.add_argument("--train", nargs="+", default=["data/sim/train"],
                       help="one or more split directories (several are concatenated)")
    train.add_argument("--out", default="data/detect")
    train.add_argument("--refiner-train", nargs="+", default=None, metavar="DIR",
                       help="the box refiner's training splits (default: the --train splits)")
    train.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="change a detect setting for this run (e.g. density_features=relative)")
    evaluate = sub.add_parser("eval", help="evaluate both methods on the simulated test split")
    evaluate.add_argument("--params", default="params.yaml")
    evaluate.add_argument("--test", default="data/sim/test")
    evaluate.add_argument("--checkpoint", default=f"data/detect/{FINAL_NAME}")
    evaluate.add_argument("--metrics", default="metrics/detect.json")
    evaluate.add_argument("--pr", default="metrics/detect_pr.csv")
    args = parser.parse_args(argv)
    cfg = load_params(args.params, getattr(args, "set", ()))
    if args.command == "train":
        if Path(args.out).exists() and not Path(args.out).is_dir():
            raise UserError(f"--out {args.out}: is a file, expected a folder")
        path = run_train(cfg, args.train, args.out, refiner_dir=args.refiner_train)
        print(f"detect train: wrote {path}")
    else:
        check_output_path(args.metrics, "--metrics")
        check_output_path(args.pr, "--pr")
        metrics = run_eval(cfg, args.test, args.checkpoint, args.metrics, args.pr)
        print(json.dumps(metrics, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
