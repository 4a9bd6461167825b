"""The second-stage box refiner (pipeline.detect.refine_net): its geometry, its training on
labelled persons, its safety check and its place in the detector."""
import math
import warnings

import numpy as np
import pytest
import torch

from pipeline.detect import DetectorConfig, load_detector
from pipeline.detect.boxes import iou_matrix
from pipeline.detect.config import RefinerConfig
from pipeline.detect.refine_net import (BoxRefinerNet, PointwiseRefiner, apply_refinement, collect_persons, perturb_box,
                                        proposal_frame_points, refine_with_net, refinement_check, refinement_target,
                                        sample_points, train_refiner)
from pipeline.detect.refine import SortedPoints
from pipeline.detect.synthetic import SyntheticDataset
from pipeline.detect.train import _body_points, save_atomic, train_detector

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py
FRAME = dict(court=(8, 5), num_points=12000, num_people=4)


def _load(p):
    return torch.load(p, map_location="cpu", weights_only=True)


def test_target_and_refinement_are_inverse_and_yaw_is_modulo_pi():
    rng = np.random.default_rng(0)
    cfg = RefinerConfig()
    for _ in range(20):
        truth = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), 0.9, 0.6, 0.4, 1.7, rng.uniform(-3, 3)])
        proposal = perturb_box(truth, cfg, rng)
        out = apply_refinement(proposal, refinement_target(truth, proposal, 0.05), 0.05)
        np.testing.assert_allclose(out[:6], truth[:6], atol=1e-5)
        assert abs((out[6] - truth[6] + math.pi / 2) % math.pi - math.pi / 2) < 1e-5
    # z / h kept when the network's height is not used
    kept = apply_refinement(proposal, refinement_target(truth, proposal, 0.0), 0.0, height=False)
    assert kept[2] == proposal[2] and kept[5] == proposal[5]


def test_points_are_read_in_the_proposal_frame():
    box = np.array([2.0, 1.0, 0.9, 0.6, 0.4, 1.8, math.pi / 2])     # facing +y
    xyz = np.array([[2.0, 1.2, 1.0], [1.9, 1.0, 0.5], [2.0, 3.0, 1.0]])  # ahead, to the right, far
    height = np.array([1.0, 0.5, 1.0])
    pts = proposal_frame_points(xyz, height, box, margin=0.1)
    np.testing.assert_allclose(pts, [[0.2, 0.0, 0.1], [0.0, 0.1, -0.4]], atol=1e-6)
    assert sample_points(pts, 5).shape == (5, 3) and sample_points(pts, 1).shape == (1, 3)
    assert len(np.unique(sample_points(pts, 2), axis=0)) == 2


def test_two_views_make_the_refined_box_independent_of_how_the_proposal_is_written():
    # a box is the same under yaw + 180 deg; reading it both ways and averaging gives one answer
    torch.manual_seed(0)
    rng = np.random.default_rng(3)
    xyz = np.c_[rng.normal(2.0, 0.2, 300), rng.normal(1.0, 0.15, 300), rng.uniform(0.2, 1.7, 300)]
    points = SortedPoints.of(xyz, xyz[:, 2].copy())
    box = np.array([2.05, 0.95, 0.9, 0.5, 0.4, 1.7, 0.3])
    turned = box.copy()
    turned[6] += math.pi
    results = {}
    for views in (1, 2):
        cfg = RefinerConfig(width=8, num_points=64, views=views)
        net = BoxRefinerNet(cfg).eval()
        torch.manual_seed(0)
        for p in net.parameters():
            p.data.normal_(0.0, 0.3)
        a, b = (refine_with_net(net, cfg, x[None], points, lambda x, y: 0.0)[0] for x in (box, turned))
        results[views] = (a, b)
        assert not np.allclose(a, box)
    a, b = results[2]
    np.testing.assert_allclose(a[:6], b[:6], atol=1e-6)
    assert abs((a[6] - b[6] + math.pi / 2) % math.pi - math.pi / 2) < 1e-6
    a, b = results[1]
    assert not np.allclose(a[:6], b[:6], atol=1e-3)      # one view depends on the writing
    # the detector runs the refiner's inference form: BatchNorms folded, 1x1 convolutions as Linear
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
    x = torch.randn(4, 64, 3)
    with torch.no_grad():
        torch.testing.assert_close(PointwiseRefiner(net)(x), net(x), atol=1e-4, rtol=1e-4)


def _persons(dataset, cfg):
    return collect_persons(_body_points((f.points, None, f.boxes), cfg)
                           for f in (dataset.frame(i) for i in range(len(dataset))))


def test_trained_refiner_improves_boxes_of_unseen_people_and_the_detector_applies_it(tmp_path):
    rcfg = RefinerConfig(epochs=40, batch_size=32, width=32, num_points=128)
    cfg = DetectorConfig(x_range=(-4.8, 4.8), y_range=(-3.2, 3.2), epochs=5, batch_size=4, lr=5e-3,
                         aug_copy_paste=0, aug_rotation=0.3, aug_point_dropout=0.0, score_threshold=0.05,
                         refiner=rcfg).validate()
    train = SyntheticDataset(5, 48, **FRAME)
    path = train_detector(train, cfg, tmp_path, progress=False)
    state = _load(path)
    check = state["refiner_check"]
    assert "refiner" in state and check["persons"] == 192 and check["frames"] == 32, check
    assert check["ap70_with"] > check["ap70_without"] and check["ap50_with"] >= check["ap50_without"] - 1
    det = load_detector(path)
    assert det.refiner is not None
    # on people of other frames, perturbed like detections, the refined boxes fit better
    check = refinement_check(det.refiner, _persons(SyntheticDataset(6, 6, **FRAME), cfg), rcfg, seed=1)
    assert check["refined_iou"] > check["proposal_iou"] + 0.02, check
    # the detector's boxes change, its scores and count do not; it can be switched off at load time
    plain = load_detector(path, refiner={"enabled": False})
    assert plain.refiner is None
    frame = SyntheticDataset(6, 1, **FRAME).frame(0)
    a, b = det(frame.points), plain(frame.points)
    assert len(a) == len(b) and np.array_equal(a.scores, b.scores)
    if len(a):
        assert not np.allclose(a.boxes, b.boxes)
    with pytest.raises(ValueError, match="box refiner does not match"):
        load_detector(path, refiner={"width": 8})
    # nested overrides merge with the saved settings; each pass refines the previous boxes
    one = load_detector(path, refiner={"passes": 1})
    assert one.cfg.refiner.passes == 1 and one.cfg.refiner.width == 32 and det.cfg.refiner.passes == 2
    c = one(frame.points)
    if len(a):
        assert not np.allclose(a.boxes, c.boxes)
        from pipeline.detect.pointpillars import prepare_cloud
        cloud = prepare_cloud(frame.points, None, det.cfg)
        body = cloud.height >= det.cfg.ground_cut
        twice = refine_with_net(det.refiner, det.cfg.refiner, c.boxes,
                                SortedPoints.of(cloud.xyz[body], cloud.height[body]), cloud.ground.z_at)
        np.testing.assert_allclose(twice, a.boxes, atol=1e-9)
    # per-epoch checkpoint; a finished run resumes at its end; other settings are refused
    assert _load(tmp_path / "checkpoints" / "refiner_last.pt")["epoch"] == rcfg.epochs - 1
    again = train_refiner(_persons(train, cfg), rcfg, cfg.seed, tmp_path / "checkpoints", save=save_atomic,
                          load=_load, progress=False)
    assert all(torch.equal(state["refiner"][k], again[k]) for k in again)
    # inference-only settings do not block resuming
    train_refiner(_persons(train, cfg), RefinerConfig(epochs=40, batch_size=32, width=32, num_points=128, passes=1,
                                                      views=1), cfg.seed, tmp_path / "checkpoints", save=save_atomic,
                  load=_load, progress=False)
    with pytest.raises(ValueError, match="detect.refiner: checkpoint"):
        train_refiner(_persons(train, cfg), RefinerConfig(epochs=41, batch_size=32, width=32, num_points=128),
                      cfg.seed, tmp_path / "checkpoints", save=save_atomic, load=_load, progress=False)


def test_a_useless_refiner_is_not_kept_and_a_disabled_one_not_trained(tmp_path):
    # too few persons: the refiner does not help the training boxes and is dropped, with a warning
    tiny = DetectorConfig(x_range=(-4.8, 4.8), y_range=(-3.2, 3.2), epochs=1, batch_size=2, aug_copy_paste=0,
                          refiner=RefinerConfig(epochs=1, width=8, num_points=32)).validate()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = train_detector(SyntheticDataset(5, 1, **FRAME), tiny, tmp_path / "b", progress=False)
    state = _load(path)
    assert state["refiner_check"]["refined_iou"] <= state["refiner_check"]["proposal_iou"]
    assert "refiner" not in state
    assert any("detect.refiner: not kept" in str(w.message) for w in caught)
    assert load_detector(path).refiner is None
    off = DetectorConfig(x_range=(-4.8, 4.8), y_range=(-3.2, 3.2), epochs=1, batch_size=2, aug_copy_paste=0,
                         refiner=RefinerConfig(enabled=False)).validate()
    path = train_detector(SyntheticDataset(5, 1, **FRAME), off, tmp_path / "c", progress=False)
    assert "refiner" not in _load(path) and not (tmp_path / "c" / "checkpoints" / "refiner_last.pt").exists()


def test_refiner_settings_are_validated():
    with pytest.raises(ValueError, match="detect.refiner.num_points"):
        DetectorConfig.from_dict({"refiner": {"num_points": 0}})
    with pytest.raises(ValueError, match="detect.refiner.yaw_uniform"):
        DetectorConfig.from_dict({"refiner": {"yaw_uniform": 1.5}})
    with pytest.raises(ValueError, match="detect.refiner.views"):
        DetectorConfig.from_dict({"refiner": {"views": 4}})
    with pytest.raises(ValueError, match="detect.refiner: must be a mapping"):
        DetectorConfig.from_dict({"refiner": 3})
    assert iou_matrix(np.zeros((0, 7)), np.zeros((0, 7))).shape == (0, 0)


def test_crop_top_leaves_overhead_structure_out_of_the_crop_and_the_refined_box():
    # a person under a lamp (mvor): with crop_top the lamp's points are not read, so the refined
    # box is the one the person alone gives; without it they change the box
    rng = np.random.default_rng(5)
    body = np.c_[rng.normal(2.0, 0.15, 400), rng.normal(1.0, 0.1, 400), rng.uniform(0.2, 1.75, 400)]
    lamp = np.c_[rng.uniform(1.7, 2.3, 150), rng.uniform(0.7, 1.3, 150), rng.uniform(2.05, 2.15, 150)]
    box = np.array([2.0, 1.0, 0.9, 0.5, 0.4, 1.8, 0.2])                # top 1.8 m above the floor
    pts = proposal_frame_points(np.r_[body, lamp], np.r_[body, lamp][:, 2], box, 0.25, max_height=2.1)
    assert len(pts) == 400 + int((lamp[:, 2] <= 2.1).sum()) and pts[:, 2].max() <= 2.1 - 0.9 + 1e-6
    torch.manual_seed(0)
    net = BoxRefinerNet(RefinerConfig(width=8, num_points=64)).eval()
    for p in net.parameters():
        p.data.normal_(0.0, 0.3)
    cut = RefinerConfig(width=8, num_points=64, crop_top=0.2)
    assert RefinerConfig(crop_top=None).validate().crop_top is None
    ground = lambda x, y: 0.0                                           # noqa: E731
    alone = refine_with_net(net, cut, box[None], SortedPoints.of(body, body[:, 2].copy()), ground)
    both = np.r_[body, lamp]
    under_lamp = refine_with_net(net, cut, box[None], SortedPoints.of(both, both[:, 2].copy()), ground)
    np.testing.assert_allclose(under_lamp, alone)
    read_all = refine_with_net(net, RefinerConfig(width=8, num_points=64), box[None],
                               SortedPoints.of(both, both[:, 2].copy()), ground)
    assert not np.allclose(read_all, alone)
    with pytest.raises(ValueError, match="detect.refiner.crop_top"):
        DetectorConfig.from_dict({"refiner": {"crop_top": -0.1}})


def test_refiner_checkpoints_written_before_crop_top_existed_still_resume(tmp_path):
    # a refiner_last.pt saved without the crop_top key reads as crop_top: null (the default), so
    # the default study's interrupted training resumes instead of failing on "other settings"
    from dataclasses import asdict
    from pipeline.detect.refine_net import training_settings
    old = {k: v for k, v in asdict(RefinerConfig()).items() if k != "crop_top"}
    assert training_settings(old) == training_settings(asdict(RefinerConfig()))
    assert training_settings(old) != training_settings(asdict(RefinerConfig(crop_top=0.3)))


def test_split_neighbours_keeps_a_close_neighbour_out_of_the_crop_in_inference_and_training():
    # two people 0.7 m apart (crowded rigs): with split_neighbours the refined box of one is what
    # that person alone gives, since every point nearer the other's centre is left out
    rng = np.random.default_rng(7)

    def person(x, y, n=300):
        return np.c_[rng.normal(x, 0.1, n), rng.normal(y, 0.1, n), rng.uniform(0.2, 1.7, n)]

    a, b = person(2.0, 1.0), person(2.7, 1.0)
    box_a = np.array([2.0, 1.0, 0.9, 0.5, 0.5, 1.8, 0.0])
    box_b = np.array([2.7, 1.0, 0.9, 0.5, 0.5, 1.8, 0.0])
    torch.manual_seed(0)
    net = BoxRefinerNet(RefinerConfig(width=8, num_points=64)).eval()
    for p in net.parameters():
        p.data.normal_(0.0, 0.3)
    ground = lambda x, y: 0.0                                           # noqa: E731
    split = RefinerConfig(width=8, num_points=64, split_neighbours=True)
    both = np.r_[a, b]
    alone = refine_with_net(net, split, box_a[None], SortedPoints.of(a, a[:, 2].copy()), ground)[0]
    crowded = refine_with_net(net, split, np.stack([box_a, box_b]), SortedPoints.of(both, both[:, 2].copy()), ground)
    np.testing.assert_allclose(crowded[0], alone)
    mixed = refine_with_net(net, RefinerConfig(width=8, num_points=64), np.stack([box_a, box_b]),
                            SortedPoints.of(both, both[:, 2].copy()), ground)
    assert not np.allclose(mixed[0], alone)
    # training crops are split the same way (between the labelled people of a frame)
    from pipeline.detect.ground import GroundPlane
    frame = [(both, both[:, 2].copy(), np.stack([box_a, box_b]), GroundPlane())]
    kept = collect_persons(frame, split_neighbours=True)
    assert [len(p[0]) for p in kept] == [300, 300]
    assert all(len(p[0]) > 300 for p in collect_persons(frame))          # default: the neighbour's too
