"""KITTI-style average precision for 3D person boxes.

Per IoU threshold: all detections of all frames sorted by score; within its frame each detection is
greedily matched to the unmatched ground-truth box of highest IoU >= threshold (a true positive),
otherwise it is a false positive (so duplicates of a found person count as false positives).
AP = mean over the 40 recall positions 1/40 .. 1 of the interpolated precision
max{precision(r') : r' >= r} (KITTI's 40-point variant), in percent."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .boxes import iou_matrix

RECALL_POSITIONS = np.linspace(0.0, 1.0, 41)[1:]


@dataclass
class APResult:
    ap: float                  # percent
    iou_threshold: float
    mode: str                  # "3d" or "bev"
    recall: np.ndarray         # PR curve over the score-sorted detections
    precision: np.ndarray
    num_gt: int
    num_det: int


def match_detections(det_boxes, det_scores, gt_boxes, iou_threshold: float, mode: str = "3d"):
    """True-positive flags (in the given detection order) for one frame, greedy by score."""
    det_boxes = np.asarray(det_boxes, dtype=np.float64).reshape(-1, 7)
    det_scores = np.asarray(det_scores, dtype=np.float64).reshape(-1)
    gt_boxes = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 7)
    if len(det_boxes) != len(det_scores):
        raise ValueError(f"det_scores: {len(det_scores)} scores for {len(det_boxes)} boxes")
    tp = np.zeros(len(det_boxes), dtype=bool)
    if len(det_boxes) == 0 or len(gt_boxes) == 0:
        return tp
    ious = iou_matrix(det_boxes, gt_boxes, mode)
    taken = np.zeros(len(gt_boxes), dtype=bool)
    for d in np.argsort(-det_scores, kind="stable"):
        candidates = np.where(~taken, ious[d], -1.0)
        g = int(np.argmax(candidates))
        if candidates[g] >= iou_threshold:
            taken[g] = True
            tp[d] = True
    return tp


def average_precision(detections, ground_truth, iou_threshold: float = 0.5,
                      mode: str = "3d") -> APResult:
    """detections: per frame (boxes (D, 7), scores (D,)); ground_truth: per frame boxes (G, 7)."""
    detections, ground_truth = list(detections), list(ground_truth)
    if len(detections) != len(ground_truth):
        raise ValueError(f"detections: {len(detections)} frames but ground_truth has {len(ground_truth)}")
    all_scores, all_tp, num_gt = [], [], 0
    for (boxes, scores), gt in zip(detections, ground_truth):
        gt = np.asarray(gt, dtype=np.float64).reshape(-1, 7)
        num_gt += len(gt)
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        all_tp.append(match_detections(boxes, scores, gt, iou_threshold, mode))
        all_scores.append(scores)
    scores = np.concatenate(all_scores) if all_scores else np.zeros(0)
    tp = np.concatenate(all_tp) if all_tp else np.zeros(0, dtype=bool)
    order = np.argsort(-scores, kind="stable")
    tp = tp[order]
    tp_cum = np.cumsum(tp)
    fp_cum = np.cumsum(~tp)
    recall = tp_cum / max(num_gt, 1)
    precision = tp_cum / np.maximum(tp_cum + fp_cum, 1)
    if num_gt == 0 or len(tp) == 0:
        ap = 0.0
    else:
        # interpolated precision: best precision at any recall >= r
        envelope = np.maximum.accumulate(precision[::-1])[::-1]
        idx = np.searchsorted(recall, RECALL_POSITIONS - 1e-12, side="left")
        reached = idx < len(recall)
        ap = 100.0 * float(np.where(reached, envelope[np.minimum(idx, len(recall) - 1)], 0.0).mean())
    return APResult(ap=ap, iou_threshold=iou_threshold, mode=mode, recall=recall,
                    precision=precision, num_gt=num_gt, num_det=len(tp))


def evaluate_detections(detections, ground_truth, thresholds=(0.5, 0.7)) -> dict[str, APResult]:
    """AP at each threshold in 3D and BEV: keys like 'AP50_3d', 'AP70_bev'."""
    detections, ground_truth = list(detections), list(ground_truth)
    out = {}
    for thr in thresholds:
        for mode in ("3d", "bev"):
            out[f"AP{int(round(thr * 100))}_{mode}"] = average_precision(detections, ground_truth, thr, mode)
    return out
