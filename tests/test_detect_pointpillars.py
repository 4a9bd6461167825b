"""PointPillars: shapes, bad input, training (learns, checkpoints, resumes exactly), loading.

Training data is the synthetic person-like fixture (pipeline.detect.synthetic), tiny sizes."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from pipeline.detect import DetectorConfig, build_model, evaluate_detections, load_detector
from pipeline.detect.pointpillars import PointPillarsDetector, fuse_batchnorm, point_features, prepare_cloud
from pipeline.detect.synthetic import SyntheticDataset, synthetic_frame
from pipeline.detect.train import build_targets, train_detector

FRAME = dict(court=(8, 5), num_points=10000, num_people=3)


def small_cfg(**kw):
    base = dict(x_range=(-4.8, 4.8), y_range=(-3.2, 3.2), epochs=2, batch_size=2, lr=5e-3,
                aug_copy_paste=0, aug_rotation=0.3, aug_point_dropout=0.0, aug_scale=(0.99, 1.01),
                score_threshold=0.2)
    base.update(kw)
    return DetectorConfig(**base).validate()


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def test_forward_shapes_and_translation_invariant_features():
    cfg = small_cfg()
    frame = synthetic_frame(0, 0, **FRAME)
    cloud = prepare_cloud(frame.points, None, cfg)
    inputs = point_features([cloud], cfg)
    feats, pillar_of_point, cells = inputs.features, inputs.pillar_of_point, inputs.pillar_cells
    above = int((cloud.height >= cfg.ground_cut).sum())
    assert feats.shape == (above, 7) and pillar_of_point.max() < len(cells)
    assert int(inputs.ground_count.sum()) == len(cloud.xyz) - above
    model = build_model(cfg).eval()
    heat, reg = model(inputs, 1)
    nx, ny = cfg.grid_shape
    assert heat.shape == (1, 1, ny // 2, nx // 2) and reg.shape == (1, 8, ny // 2, nx // 2)
    # shifting the cloud and the range by whole pillars gives the same features
    shift = np.array([10 * cfg.pillar_size, -5 * cfg.pillar_size, 0.0], dtype=np.float32)
    moved_cfg = small_cfg(x_range=(cfg.x_range[0] + shift[0], cfg.x_range[1] + shift[0]),
                          y_range=(cfg.y_range[0] + shift[1], cfg.y_range[1] + shift[1]))
    moved = prepare_cloud(frame.points + shift, None, moved_cfg)
    moved_inputs = point_features([moved], moved_cfg)
    torch.testing.assert_close(moved_inputs.features, feats, atol=1e-4, rtol=0)
    assert torch.equal(moved_inputs.pillar_cells, cells)
    # folding BatchNorm for inference changes nothing but rounding
    with torch.no_grad():
        for module in model.modules():          # non-trivial BN statistics
            if isinstance(module, (torch.nn.BatchNorm1d, torch.nn.BatchNorm2d)):
                module.running_mean.uniform_(-0.5, 0.5)
                module.running_var.uniform_(0.5, 2.0)
        ref = model(inputs, 1)
        fused = fuse_batchnorm(model)(inputs, 1)
    torch.testing.assert_close(fused[0], ref[0], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(fused[1], ref[1], atol=1e-4, rtol=1e-4)


def test_targets_mark_each_person_centre():
    cfg = small_cfg()
    frame = synthetic_frame(0, 0, **FRAME)
    cloud = prepare_cloud(frame.points, None, cfg)
    heat, reg, mask = build_targets([frame.boxes], [cloud.ground], cfg)
    assert int(mask.sum()) == len(frame.boxes)
    assert float(heat.max()) == pytest.approx(1.0)
    # decoding the targets gives back the boxes' log sizes
    np.testing.assert_allclose(np.sort(reg[0, 3][mask[0]].numpy()), np.sort(np.log(frame.boxes[:, 3])), atol=1e-5)


def test_bad_input_empty_nan_out_of_range():
    cfg = small_cfg()
    det = PointPillarsDetector(build_model(cfg), cfg)
    assert len(det(np.zeros((0, 3), dtype=np.float32))) == 0
    with pytest.warns(RuntimeWarning, match="configured range"):
        out = det(np.random.default_rng(0).uniform(500, 600, (1000, 3)))
    assert len(out) == 0
    frame = synthetic_frame(0, 0, **FRAME)
    pts = frame.points.copy()
    pts[::10] = np.nan
    with pytest.warns(RuntimeWarning, match="non-finite"):
        out = det(pts)
    assert out.boxes.shape[1] == 7 and np.isfinite(out.boxes).all()
    with pytest.raises(ValueError, match=r"points: expected an \(N, 3"):
        det(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="detect.pillar_size"):
        small_cfg(pillar_size=0.0)
    with pytest.raises(ValueError, match="detect.x_range"):
        small_cfg(x_range=(5.0, 1.0))


def test_training_learns_to_find_people(tmp_path):
    cfg = small_cfg(epochs=30)
    path = train_detector(SyntheticDataset(1, 4, **FRAME), cfg, tmp_path, progress=False)
    det = load_detector(path)
    test = SyntheticDataset(7, 6, **FRAME)
    frames = [test.frame(i) for i in range(len(test))]
    dets = [det(f.points) for f in frames]
    res = evaluate_detections([(d.boxes, d.scores) for d in dets], [f.boxes for f in frames], (0.3,))
    assert res["AP30_bev"].ap >= 80, f"held-out BEV AP30 {res['AP30_bev'].ap:.1f}"
    # the same persons on another site, off the trained grid: covering() grows the grid over the
    # area and the network (run on the inputs' grid) finds them as well
    from pipeline.detect import covering

    shift = np.array([19.2, -9.6, 0.0])      # whole strides of the backbone (4 pillars)
    wide = covering(det, ((14.0, -13.0), (24.0, -6.0)))
    assert wide.model is det.model and det.cfg.x_range == cfg.x_range
    moved = [wide((f.points + shift).astype(np.float32)) for f in frames]
    res_moved = evaluate_detections([(d.boxes, d.scores) for d in moved],
                                    [f.boxes + np.r_[shift, np.zeros(4)] for f in frames], (0.3,))
    assert res_moved["AP30_bev"].ap >= 80, f"moved BEV AP30 {res_moved['AP30_bev'].ap:.1f}"
    with pytest.warns(RuntimeWarning, match="none of the"):       # the trained grid alone: nothing
        assert len(det((frames[0].points + shift).astype(np.float32)).boxes) == 0
    history = torch.load(path, weights_only=True)["history"]
    assert history[-1]["loss"] < 0.5 * history[0]["loss"]
    # inference settings can be overridden at load time, shape settings cannot
    assert load_detector(path, score_threshold=0.9).cfg.score_threshold == 0.9
    with pytest.raises(ValueError, match="pillar_size"):
        load_detector(path, pillar_size=0.2)


class Interrupt(Exception):
    pass


def test_checkpoints_every_epoch_and_exact_resume(tmp_path):
    cfg = small_cfg(epochs=3, aug_copy_paste=2, aug_point_dropout=0.1)
    data = SyntheticDataset(2, 3, **FRAME)
    straight = train_detector(data, cfg, tmp_path / "a", progress=False)
    ckpts = sorted(p.name for p in (tmp_path / "a" / "checkpoints").iterdir())
    assert ckpts == ["epoch_000.pt", "epoch_001.pt", "epoch_002.pt", "last.pt", "refiner_last.pt"]

    def stop(epoch, step):
        if epoch == 1 and step == 1:
            raise Interrupt
    with pytest.raises(Interrupt):
        train_detector(data, cfg, tmp_path / "b", progress=False, after_step=stop)
    assert torch.load(tmp_path / "b" / "checkpoints" / "last.pt", weights_only=True)["epoch"] == 0
    assert not list((tmp_path / "b").rglob("*.tmp")), "no half-written checkpoint left behind"
    resumed = train_detector(data, cfg, tmp_path / "b", progress=False)
    a = torch.load(straight, weights_only=True)["model"]
    b = torch.load(resumed, weights_only=True)["model"]
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert straight.read_bytes() == resumed.read_bytes()      # DVC hashes the file's bytes
    # resuming with an incompatible config is a clear error
    with pytest.raises(ValueError, match=r"^lr: checkpoint .* was trained with 0\.005, config says 0\.001;"):
        train_detector(data, replace(cfg, lr=1e-3), tmp_path / "b", progress=False)
    # so is another number of epochs: the one-cycle schedule spans the whole run
    with pytest.raises(ValueError, match="epochs: checkpoint .* was trained with 3"):
        train_detector(data, replace(cfg, epochs=4), tmp_path / "b", progress=False)
    # and other augmentation, or other training frames
    with pytest.raises(ValueError, match="aug_flip: checkpoint .* was trained with True"):
        train_detector(data, replace(cfg, aug_flip=False), tmp_path / "b", progress=False)
    with pytest.raises(ValueError, match="frames: checkpoint .* was trained on 3 frames, this run has 4"):
        train_detector(SyntheticDataset(2, 4, **FRAME), cfg, tmp_path / "b", progress=False)


def test_training_frames_may_be_plain_dicts(tmp_path):
    frames = [{"points": f.points, "boxes": f.boxes} for f in (synthetic_frame(3, i, **FRAME) for i in range(2))]
    path = train_detector(iter(frames), small_cfg(epochs=1), tmp_path, progress=False)
    assert path.is_file()
    with pytest.raises(ValueError, match="'points' and 'boxes'"):
        train_detector([{"points": frames[0]["points"]}], small_cfg(epochs=1), tmp_path / "x", progress=False)


def test_point_refinement_pulls_boxes_onto_the_people():
    from pipeline.detect.pointpillars import Detections, refine_boxes
    cfg = small_cfg()
    frame = synthetic_frame(4, 0, ground_z=-1.235, court=(8, 5), num_points=30000, num_people=3)
    cloud = prepare_cloud(frame.points, None, cfg)
    off = frame.boxes.copy()
    off[:, 0] += 0.15                     # regressed centres a half cell off
    off[:, 2] += 0.2                      # floating
    off[:, 5] -= 0.3                      # too short
    refined = refine_boxes(Detections(off, np.ones(len(off))), cloud, cfg.ground_cut, margin=0.0).boxes
    before = np.hypot(*(off[:, :2] - frame.boxes[:, :2]).T)
    after = np.hypot(*(refined[:, :2] - frame.boxes[:, :2]).T)
    assert (after < before).all() and after.mean() < 0.5 * before.mean()
    np.testing.assert_allclose(refined[:, 2] - refined[:, 5] / 2, -1.235, atol=0.03)   # on the floor
    np.testing.assert_allclose(refined[:, 5], frame.boxes[:, 5], atol=0.1)
    np.testing.assert_array_equal(refined[:, 6], off[:, 6])                           # yaw kept
