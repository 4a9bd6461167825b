"""Detect people in a point cloud file:

    python -m pipeline.detect cloud.pcd [--method cluster|pointpillars --checkpoint ckpt.pt]
                              [--range XMIN XMAX YMIN YMAX | --auto-range] [--json out.json]

Prints one line per box: score cx cy cz l w h yaw. `--auto-range` takes the x/y range from the
cloud itself, robustly: the 0.5-99.5 percentiles of x and y, widened by 1 m, so that a few stray
returns (a reflection at 1e6 m) do not blow up the grid; the points left outside are reported on
stderr and ignored."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from sim.errors import UserError, cli_entry

AUTO_RANGE_PERCENTILES = (0.5, 99.5)
AUTO_RANGE_MARGIN_M = 1.0


def auto_range(points: np.ndarray) -> tuple[tuple[float, float], tuple[float, float], int]:
    """(x_range, y_range, number of points outside) from finite (N, 3) points (see module doc)."""
    lo = np.percentile(points[:, :2], AUTO_RANGE_PERCENTILES[0], axis=0) - AUTO_RANGE_MARGIN_M
    hi = np.percentile(points[:, :2], AUTO_RANGE_PERCENTILES[1], axis=0) + AUTO_RANGE_MARGIN_M
    outside = int((~((points[:, :2] >= lo) & (points[:, :2] <= hi)).all(axis=1)).sum())
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), outside


@cli_entry
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.detect", description=__doc__.splitlines()[0])
    parser.add_argument("cloud", help=".pcd or .ply point cloud")
    parser.add_argument("--method", choices=["cluster", "pointpillars"], default="cluster")
    parser.add_argument("--checkpoint", help="weights written by train_detector (pointpillars)")
    parser.add_argument("--range", nargs=4, type=float, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                        help="x/y range to search (default: the configured range)")
    parser.add_argument("--auto-range", action="store_true",
                        help="use the cloud's own x/y extent (robust to stray points) as the range")
    parser.add_argument("--score-threshold", type=float, help="override the score threshold")
    parser.add_argument("--json", help="also write the boxes to this JSON file")
    args = parser.parse_args(argv)

    from pipeline.cli import check_output_path

    from . import DetectorConfig, make_detector, read_cloud
    from .ground import sanitize_points
    if args.json:
        check_output_path(args.json, "--json")
    if args.method == "pointpillars" and not args.checkpoint:
        raise UserError("--checkpoint: the pointpillars method needs a trained checkpoint (.pt)")
    points, intensity = read_cloud(args.cloud)
    finite, intensity = sanitize_points(points, intensity, name=args.cloud)   # warns about NaN rows
    if len(finite) == 0:
        # documented (docs/detection.md, "Bad input"): nobody in an empty cloud, as the library
        # returns; said on stderr, so a frame without returns is not mistaken for a quiet scene
        print(f"warning: {args.cloud}: " + ("the cloud holds no points" if len(points) == 0 else
              f"no finite points (all {len(points)} have NaN/inf coordinates)") + ": nobody detected",
              file=sys.stderr)
        report(args, np.zeros((0, 7)), np.zeros(0))
        return 0
    overrides = {}
    if args.auto_range:
        x_range, y_range, outside = auto_range(finite)
        overrides.update(x_range=x_range, y_range=y_range)
        print(f"auto-range: x [{x_range[0]:.2f}, {x_range[1]:.2f}] m, y [{y_range[0]:.2f}, {y_range[1]:.2f}] m "
              f"(percentiles {AUTO_RANGE_PERCENTILES[0]}-{AUTO_RANGE_PERCENTILES[1]} + {AUTO_RANGE_MARGIN_M} m); "
              f"{outside} of {len(finite)} points outside, ignored", file=sys.stderr)
    elif args.range:
        overrides.update(x_range=tuple(args.range[:2]), y_range=tuple(args.range[2:]))
    if args.score_threshold is not None:
        overrides["score_threshold"] = args.score_threshold
    if args.method == "pointpillars":
        detector = make_detector("pointpillars", checkpoint=args.checkpoint, **overrides)
    else:
        detector = make_detector("cluster", DetectorConfig(**overrides).validate())
    detections = detector(finite, intensity)
    report(args, detections.boxes, detections.scores)
    return 0


def report(args, boxes, scores) -> None:
    """The boxes on stdout (and in --json)."""
    from sim.atomic import write_text_atomic

    print(f"{len(boxes)} people in {args.cloud} ({args.method})")
    print("score      cx       cy       cz      l     w     h     yaw")
    for box, score in zip(boxes, scores):
        print(f"{score:.3f} " + " ".join(f"{v:8.3f}" if k < 3 else f"{v:5.2f}" for k, v in enumerate(box)))
    if args.json:
        write_text_atomic(args.json, json.dumps({
            "cloud": str(args.cloud), "method": args.method,
            "boxes": np.round(np.asarray(boxes).reshape(-1, 7), 4).tolist(),
            "scores": np.round(np.asarray(scores), 4).tolist(),
            "box_format": ["cx", "cy", "cz", "l", "w", "h", "yaw"]}, indent=1))


if __name__ == "__main__":
    sys.exit(main())
