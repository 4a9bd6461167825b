"""Detect people in a point cloud file:

    python -m pipeline.detect cloud.pcd [--method cluster|pointpillars --checkpoint ckpt.pt]
                              [--range XMIN XMAX YMIN YMAX | --auto-range] [--json out.json]

Prints one line per box: score cx cy cz l w h yaw."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.detect", description=__doc__.splitlines()[0])
    parser.add_argument("cloud", help=".pcd or .ply point cloud")
    parser.add_argument("--method", choices=["cluster", "pointpillars"], default="cluster")
    parser.add_argument("--checkpoint", help="weights written by train_detector (pointpillars)")
    parser.add_argument("--range", nargs=4, type=float, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                        help="x/y range to search (default: the configured range)")
    parser.add_argument("--auto-range", action="store_true",
                        help="use the cloud's own x/y bounding box as the range")
    parser.add_argument("--score-threshold", type=float, help="override the score threshold")
    parser.add_argument("--json", help="also write the boxes to this JSON file")
    args = parser.parse_args(argv)

    from . import DetectorConfig, make_detector, read_cloud
    from .ground import sanitize_points
    try:
        points, intensity = read_cloud(args.cloud)
        overrides = {}
        if args.auto_range:
            finite, _ = sanitize_points(points, None, name=args.cloud)
            if len(finite) == 0:
                raise ValueError(f"{args.cloud}: no finite points")
            lo, hi = finite.min(axis=0), finite.max(axis=0)
            overrides.update(x_range=(float(lo[0]), float(hi[0]) + 1e-3),
                             y_range=(float(lo[1]), float(hi[1]) + 1e-3))
        elif args.range:
            overrides.update(x_range=tuple(args.range[:2]), y_range=tuple(args.range[2:]))
        if args.score_threshold is not None:
            overrides["score_threshold"] = args.score_threshold
        if args.method == "pointpillars":
            detector = make_detector("pointpillars", checkpoint=args.checkpoint, **overrides)
        else:
            detector = make_detector("cluster", DetectorConfig(**overrides).validate())
        detections = detector(points, intensity)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"{len(detections)} people in {args.cloud} ({args.method})")
    print("score      cx       cy       cz      l     w     h     yaw")
    for box, score in zip(detections.boxes, detections.scores):
        print(f"{score:.3f} " + " ".join(f"{v:8.3f}" if k < 3 else f"{v:5.2f}" for k, v in enumerate(box)))
    if args.json:
        Path(args.json).write_text(json.dumps({
            "cloud": str(args.cloud), "method": args.method,
            "boxes": np.round(detections.boxes, 4).tolist(),
            "scores": np.round(detections.scores, 4).tolist(),
            "box_format": ["cx", "cy", "cz", "l", "w", "h", "yaw"]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
