"""Rotated-box IoU, NMS and KITTI-style AP on hand-computed cases."""
import numpy as np
import pytest

from pipeline.detect.boxes import bev_corners, iou_matrix, rotated_nms
from pipeline.detect.evaluate import RECALL_POSITIONS, average_precision, evaluate_detections

UNIT = np.array([0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 0.0])


def shifted(box, dx=0.0, dy=0.0, dz=0.0, yaw=None):
    out = np.array(box, dtype=float).copy()
    out[:3] += [dx, dy, dz]
    if yaw is not None:
        out[6] = yaw
    return out


def test_identical_boxes_iou_one():
    assert iou_matrix([UNIT], [UNIT], "3d")[0, 0] == pytest.approx(1.0)
    assert iou_matrix([UNIT], [UNIT], "bev")[0, 0] == pytest.approx(1.0)


def test_half_shifted_unit_boxes_iou_one_third():
    # overlap 0.5, union 1.5
    assert iou_matrix([UNIT], [shifted(UNIT, dx=0.5)], "3d")[0, 0] == pytest.approx(1 / 3)
    assert iou_matrix([UNIT], [shifted(UNIT, dy=0.5)], "bev")[0, 0] == pytest.approx(1 / 3)
    # half shifted in height only: BEV IoU 1, 3D IoU 1/3
    assert iou_matrix([UNIT], [shifted(UNIT, dz=0.5)], "bev")[0, 0] == pytest.approx(1.0)
    assert iou_matrix([UNIT], [shifted(UNIT, dz=0.5)], "3d")[0, 0] == pytest.approx(1 / 3)


def test_rotated_square_analytic_iou():
    # unit square vs the same square rotated 45 deg about its centre: the overlap is a regular
    # octagon of area 2(sqrt2 - 1); IoU = 2(sqrt2-1) / (2 - 2(sqrt2-1)) = 1/sqrt2
    inter = 2 * (np.sqrt(2) - 1)
    expected = inter / (2 - inter)
    got = iou_matrix([UNIT], [shifted(UNIT, yaw=np.pi / 4)], "bev")[0, 0]
    assert got == pytest.approx(expected, abs=1e-9)
    assert got == pytest.approx(1 / np.sqrt(2), abs=1e-9)


def test_yaw_symmetries_and_disjoint():
    box = np.array([1.0, 2.0, 0.9, 0.4, 0.6, 1.8, 0.3])
    same = box.copy()
    same[6] += np.pi                                   # a box is symmetric under yaw + pi
    swapped = np.r_[box[:3], box[4], box[3], box[5], box[6] + np.pi / 2]   # l<->w, yaw + 90 deg
    assert iou_matrix([box], [same])[0, 0] == pytest.approx(1.0)
    assert iou_matrix([box], [swapped])[0, 0] == pytest.approx(1.0)
    assert iou_matrix([box], [shifted(box, dx=5)])[0, 0] == 0.0
    assert iou_matrix(np.zeros((0, 7)), [box]).shape == (0, 1)


def test_bev_corners_counter_clockwise_and_rotated():
    corners = bev_corners([0, 0, 0, 2.0, 1.0, 1.0, np.pi / 2])
    # length 2 now along y
    assert np.ptp(corners[:, 1]) == pytest.approx(2.0)
    assert np.ptp(corners[:, 0]) == pytest.approx(1.0)
    x, y = corners[:, 0], corners[:, 1]
    assert 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) > 0


def test_rotated_nms_drops_overlaps_keeps_distinct():
    boxes = [UNIT, shifted(UNIT, dx=0.1), shifted(UNIT, dx=3.0)]
    keep = rotated_nms(boxes, [0.5, 0.9, 0.8], iou_threshold=0.3)
    assert keep.tolist() == [1, 2]


def test_ap_identical_is_100_and_curve_returned():
    gt = [np.array([UNIT, shifted(UNIT, dx=3)]), np.array([shifted(UNIT, dy=4)])]
    dets = [(g, np.linspace(0.9, 0.8, len(g))) for g in gt]
    res = evaluate_detections(dets, gt)
    for key in ("AP50_3d", "AP70_3d", "AP50_bev", "AP70_bev"):
        assert res[key].ap == pytest.approx(100.0)
    r = res["AP50_3d"]
    assert r.num_gt == 3 and r.num_det == 3
    np.testing.assert_allclose(r.recall, [1 / 3, 2 / 3, 1.0])
    np.testing.assert_allclose(r.precision, [1.0, 1.0, 1.0])


def test_ap_no_detections_is_zero():
    res = average_precision([(np.zeros((0, 7)), np.zeros(0))], [np.array([UNIT])], 0.5)
    assert res.ap == 0.0 and len(res.recall) == 0


def test_duplicates_are_false_positives():
    # one person, detected twice: the second copy is a false positive -> precision 1/2 at recall 1
    gt = [np.array([UNIT])]
    res = average_precision([(np.array([UNIT, UNIT]), np.array([0.9, 0.8]))], gt, 0.5)
    np.testing.assert_allclose(res.precision, [1.0, 0.5])
    np.testing.assert_allclose(res.recall, [1.0, 1.0])
    assert res.ap == pytest.approx(100.0)     # the envelope at every recall is still precision 1
    # the higher-scored copy is wrong: recall 1 is reached only at precision 1/2
    wrong_first = (np.array([shifted(UNIT, dx=5), UNIT]), np.array([0.9, 0.8]))
    res = average_precision([wrong_first], gt, 0.5)
    assert res.ap == pytest.approx(50.0)


def test_half_recall_and_iou_thresholds():
    # two people, one found exactly, one found by a box with 3D IoU 1/3 (half-shifted)
    gt = [np.array([UNIT, shifted(UNIT, dx=5)])]
    dets = [(np.array([UNIT, shifted(UNIT, dx=5.5)]), np.array([0.9, 0.8]))]
    assert average_precision(dets, gt, 0.5).ap == pytest.approx(50.0)
    assert average_precision(dets, gt, 0.3).ap == pytest.approx(100.0)
    # 40-point interpolation: recall 1/2 exactly covers 20 of the 40 positions
    assert (RECALL_POSITIONS <= 0.5 + 1e-12).sum() == 20


def test_mismatched_frames_is_an_error():
    with pytest.raises(ValueError, match="frames"):
        average_precision([(np.zeros((0, 7)), np.zeros(0))], [], 0.5)
