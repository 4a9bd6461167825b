"""Detection speed on one synthetic basketball frame (4 sensors, 10 people, ~120,000 points,
28 x 15 m court inside the default 36 x 19.2 m range):

    python -m pipeline.detect.bench [--threads 2] [--checkpoint data/detect/pointpillars.pt]

`detect_background_latency_ms` is PointPillars behind the static-background model
(pipeline.detect.background) with a full history: the same frame every call, so every voxel is
static, the model's worst case (the largest structures to label).

prints `name: value` lines. Two torch threads by default, the target's "2 CPU cores" (session 4 on
the 2-core VM: 58-79 ms at 2 threads, 83-107 at 1); on a machine busy with other work, two
threads can be slower than one (sessions 1-2 measured 2-3x), so `--threads 1` is the check there
(docs/detection.md).
Without a trained checkpoint the PointPillars latency is measured with an untrained network whose score threshold is 0 and max_detections 16, so that 32 heatmap peaks go
through decoding and rotated NMS, about what a trained model passes for 10 people."""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from pipeline.threads import torch_threads
from sim.errors import UserError, cli_entry

from .config import DetectorConfig
from .synthetic import synthetic_frame


def _times_ms(fn, repeats: int) -> tuple[float, float, float]:
    """(median wall, min wall, median process CPU) time per call in ms. On a shared machine the
    wall times include waiting for other processes; with one thread the process CPU time is
    close to the wall time the call would take on an idle core."""
    fn()                                      # warm-up (allocations, oneDNN kernel selection)
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(1000 * (time.perf_counter() - start))
        cpu.append(1000 * (time.process_time() - start_cpu))
    return statistics.median(wall), min(wall), statistics.median(cpu)


def anchor_match_study(boxes: np.ndarray, cfg: DetectorConfig, anchor_lw=(0.40, 0.50),
                       positive_iou: float = 0.5) -> dict[str, float]:
    """What an anchor-based head would see: anchors of person size `anchor_lw` at yaw 0 and 90
    degrees on every output cell (PointPillars' pedestrian rule: positive if BEV IoU >= 0.5).
    Returns the fraction of people with no positive anchor and the mean best-anchor IoU. The
    centre-based head assigns every person exactly its centre cell, so its fraction is 0."""
    from .boxes import iou_matrix
    cell = cfg.pillar_size * cfg.output_stride
    no_positive, best = 0, []
    for box in boxes:
        # the anchors near the person: cell centres within 2 cells, both orientations
        ix = np.floor((box[0] - cfg.x_range[0]) / cell) + np.arange(-2, 3)
        iy = np.floor((box[1] - cfg.y_range[0]) / cell) + np.arange(-2, 3)
        gx, gy = np.meshgrid(cfg.x_range[0] + (ix + 0.5) * cell, cfg.y_range[0] + (iy + 0.5) * cell)
        anchors = [[x, y, box[2], anchor_lw[0], anchor_lw[1], box[5], yaw]
                   for x, y in zip(gx.ravel(), gy.ravel()) for yaw in (0.0, np.pi / 2)]
        ious = iou_matrix(np.array(anchors), box[None], "bev")[:, 0]
        best.append(ious.max())
        no_positive += int(ious.max() < positive_iou)
    return {"detect_anchor_no_positive_frac": no_positive / max(len(boxes), 1),
            "detect_anchor_best_iou_mean": float(np.mean(best)) if best else 0.0}


DEFAULT_CHECKPOINT = Path("data/detect/pointpillars.pt")


def run(threads: int = 2, repeats: int = 9, checkpoint=DEFAULT_CHECKPOINT) -> dict[str, float]:
    with torch_threads(threads):
        return _run(repeats, checkpoint)


def _run(repeats: int, checkpoint) -> dict[str, float]:
    from . import ClusterDetector
    from .pointpillars import PointPillarsDetector, build_model, load_detector

    frame = synthetic_frame(0, 0, num_people=10, court=(28.0, 15.0), num_points=120_000)
    trained = checkpoint is not None and Path(checkpoint).is_file()
    if trained:
        pointpillars = load_detector(checkpoint)
    else:
        cfg = DetectorConfig(score_threshold=0.0, max_detections=16).validate()
        pointpillars = PointPillarsDetector(build_model(cfg), cfg)
    cluster = ClusterDetector(DetectorConfig().validate())
    pp_median, pp_min, pp_cpu = _times_ms(lambda: pointpillars(frame.points, frame.point_intensity), repeats)
    cl_median, cl_min, cl_cpu = _times_ms(lambda: cluster(frame.points, frame.point_intensity), repeats)
    from .background import SequenceDetector
    from .config import BackgroundConfig
    background = BackgroundConfig(enabled=True)
    sequence = SequenceDetector(pointpillars, background)
    for _ in range(background.window):              # a full history before timing
        sequence(frame.points, frame.point_intensity)
    bg_median, bg_min, bg_cpu = _times_ms(lambda: sequence(frame.points, frame.point_intensity), repeats)
    figures = {
        "detect_points": float(len(frame.points)),
        "detect_latency_ms": pp_median,
        "detect_latency_min_ms": pp_min,
        "detect_latency_cpu_ms": pp_cpu,
        "detect_background_latency_ms": bg_median,
        "detect_background_latency_min_ms": bg_min,
        "detect_background_latency_cpu_ms": bg_cpu,
        "detect_background_removed_points": float(sequence.last_removed),
        "detect_cluster_latency_ms": cl_median,
        "detect_cluster_latency_min_ms": cl_min,
        "detect_cluster_latency_cpu_ms": cl_cpu,
        "detect_threads": float(torch.get_num_threads()),
        "detect_trained_checkpoint": float(trained),
    }
    boxes = np.concatenate([synthetic_frame(0, i, num_people=10, court=(28.0, 15.0),
                                            num_points=20_000).boxes for i in range(10)])
    figures.update(anchor_match_study(boxes, pointpillars.cfg))
    nx, ny = pointpillars.cfg.grid_shape
    figures["detect_bev_cells"] = float(nx * ny)
    figures["detect_params"] = float(sum(p.numel() for p in pointpillars.model.parameters()))
    return figures


@cli_entry
def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pipeline.detect.bench")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--checkpoint", default=None,
                        help=f"trained weights (default: {DEFAULT_CHECKPOINT} when it exists, else an untrained net)")
    args = parser.parse_args(argv)
    if args.threads < 1 or args.repeats < 1:
        raise UserError("--threads/--repeats: must be >= 1")
    if args.checkpoint is None:
        args.checkpoint = DEFAULT_CHECKPOINT
    elif not Path(args.checkpoint).is_file():   # asked for by name: never silently untrained
        raise UserError(f"--checkpoint {args.checkpoint}: no such file")
    for name, value in run(args.threads, args.repeats, args.checkpoint).items():
        print(f"{name}: {value:.2f}" if not float(value).is_integer() else f"{name}: {int(value)}")


if __name__ == "__main__":
    main()
