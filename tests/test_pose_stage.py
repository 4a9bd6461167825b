import csv
import json
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.pose.samples import detections_from_joints, synthetic_cameras, synthetic_points, synthetic_skeleton
from pipeline.pose.stage import PoseStageConfig, evaluate, load_stage_config, pretrain
from sim.rng import rng_for


class FakeDataset:
    """Same API as sim.dataset.SimDataset for what the stage uses: len() and frame(i, labels)."""

    def __init__(self, n_frames, seed):
        self.n, self.seed = n_frames, seed

    def __len__(self):
        return self.n

    def frame(self, i, labels=True):
        rng = rng_for(self.seed, "fake_frame", i)
        joints = np.stack([synthetic_skeleton(rng, root_xy=(-1.5, 0.0)), synthetic_skeleton(rng, root_xy=(1.5, 0.5))])
        cams = synthetic_cameras([0.0, 0.0, 1.0], n_views=3, radius=9.0, rng=rng)
        pts = np.concatenate([synthetic_points(j, rng, 120) for j in joints]).astype(np.float32)
        det = np.stack([detections_from_joints(j, cams, rng) for j in joints])
        lo, hi = joints.min(1) - 0.1, joints.max(1) + 0.1
        boxes = np.concatenate([(lo + hi) / 2, hi - lo, np.zeros((2, 1))], 1)
        return SimpleNamespace(index=i, points=pts, cameras=cams, det2d=det, person_ids=np.array([0, 1]),
                               joints15=joints if labels else None, boxes=boxes if labels else None)


def _cfg(tmp_path):
    return PoseStageConfig.from_dict({
        "width": 4, "cube": {"grid": 8}, "train": {"epochs": 1, "batch_size": 4, "progress": False},
        "out_dir": str(tmp_path / "pose"), "metrics": str(tmp_path / "metrics/pose.json"),
        "per_joint_csv": str(tmp_path / "metrics/pose_per_joint.csv"),
        "max_train_persons": 8, "max_test_persons": 6})


def test_pretrain_then_evaluate_writes_checkpoints_and_metrics(tmp_path):
    cfg = _cfg(tmp_path)
    hist = pretrain(cfg, FakeDataset(5, seed=0))
    assert set(hist) == {"fused", "lidar_only", "camera_only"}
    for v in hist:
        assert (tmp_path / "pose" / f"{v}.pt").is_file()
    table = evaluate(cfg, FakeDataset(3, seed=1))
    on_disk = json.loads((tmp_path / "metrics/pose.json").read_text())
    assert on_disk == json.loads(json.dumps(table))
    for m in ("fused", "lidar_only", "camera_only", "dlt"):
        for k in ("mpjpe", "pa_mpjpe", "rr_mpjpe"):
            assert np.isfinite(on_disk[m][k]) and on_disk[m][k] >= 0
        assert on_disk[m]["count"] == 6
    # noisy-but-good 2D detections from 3 views: DLT is accurate on this data
    assert on_disk["dlt"]["mpjpe"] < 60
    rows = list(csv.DictReader(open(tmp_path / "metrics/pose_per_joint.csv")))
    assert len(rows) == 4 * 15 and {r["method"] for r in rows} == {"fused", "lidar_only", "camera_only", "dlt"}
    assert on_disk["config"]["tta_views"] == 1 and "mpjpe_single_view" not in on_disk["fused"]
    # the fusion check, per evaluated rig: fused minus camera only
    assert on_disk["fused_minus_camera_only_mm"] == round(on_disk["fused"]["mpjpe"] - on_disk["camera_only"]["mpjpe"], 2)
    # test-time views: the one-view figure is kept beside the averaged one, and equals the plain run
    cfg.tta_views = 3
    tta = evaluate(cfg, FakeDataset(3, seed=1))
    assert tta["config"]["tta_views"] == 3
    for m in ("fused", "lidar_only", "camera_only"):
        assert tta[m]["mpjpe_single_view"] == pytest.approx(table[m]["mpjpe"], abs=0.01)
        assert tta[m]["mpjpe"] != table[m]["mpjpe"]
    assert tta["dlt"] == table["dlt"]


def test_params_file_reading_and_validation(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("seed: 1\npose:\n  model: paper\n  cube:\n    grid: 16\n")
    cfg = load_stage_config(p)
    assert cfg.model == "paper" and cfg.cube.grid == 16 and cfg.train.epochs == 4
    p.write_text("pose:\n  cube:\n    gird: 16\n")
    with pytest.raises(ValueError, match="pose.cube.gird"):
        load_stage_config(p)
    p.write_text("pose:\n  variants: [fused, sonar]\n")
    with pytest.raises(ValueError, match="variants"):
        load_stage_config(p)
    with pytest.raises(ValueError, match="params file not found"):
        load_stage_config(tmp_path / "nope.yaml")
    p.write_text("pose:\n  tta_views: 0\n")
    with pytest.raises(ValueError, match="tta_views"):
        load_stage_config(p)
    p.write_text("seed: 1\n")
    assert load_stage_config(p).model == "fast"


def test_stage_cli_reads_params_and_datasets(tmp_path, monkeypatch, capsys):
    import pipeline.pose.stage as stage
    opened = []

    def fake_open(path):
        opened.append(path)
        return FakeDataset(3, seed=0 if path.endswith("train") else 1)

    monkeypatch.setattr(stage, "_open_dataset", fake_open)
    p = tmp_path / "params.yaml"
    p.write_text(f"""
pose:
  width: 4
  variants: [fused, camera_only]
  cube: {{grid: 8}}
  train: {{epochs: 1, batch_size: 4, progress: false}}
  out_dir: {tmp_path}/pose
  metrics: {tmp_path}/m/pose.json
  per_joint_csv: {tmp_path}/m/pj.csv
  train_data: {tmp_path}/sim/train
  test_data: {tmp_path}/sim/test
  max_train_persons: 4
  max_test_persons: 4
""")
    stage.main(["pretrain", "--params", str(p)])
    stage.main(["evaluate", "--params", str(p)])
    assert opened == [f"{tmp_path}/sim/train", f"{tmp_path}/sim/test"]
    out = capsys.readouterr().out
    assert "fused: MPJPE" in out and "camera_only: MPJPE" in out and "dlt: MPJPE" in out
    table = json.loads((tmp_path / "m/pose.json").read_text())
    assert set(table) == {"fused", "camera_only", "dlt", "config", "fused_minus_camera_only_mm"}
    assert not (tmp_path / "pose" / "lidar_only.pt").exists()


def test_shared_encoding_predictions_equal_separate_ones():
    import torch

    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.predict import predict, predict_many
    from pipeline.pose.samples import synthetic_sample
    from pipeline.pose.volume import CubeConfig
    samples = [synthetic_sample(9, i, n_points=60) for i in range(3)]
    ests = {}
    for m in ("fused", "lidar_only", "camera_only"):
        torch.manual_seed(0)
        e = PoseEstimator(PoseModelConfig(width=4, modality=m), CubeConfig(grid=8)).eval()
        torch.nn.init.normal_(e.net.out.weight)
        ests[m] = e
    shared = predict_many(ests, samples, batch_size=2)
    for m, e in ests.items():
        j, h = predict(e, samples)
        # batches of 2 and of 16 pad the heatmap windows to different sizes: equal up to float32
        # rounding of the sampling grid (microns here, with the deliberately sharp random scores)
        assert np.allclose(shared[m][0], j, atol=1e-5) and np.allclose(shared[m][1], h, atol=1e-4)


def test_match_boxes_is_one_to_one_and_gated():
    from pipeline.detect.track import match_boxes

    gt = np.array([[0, 0, 1, .5, .5, 1.8, 0], [2, 0, 1, .5, .5, 1.8, 0]], float)
    det = np.array([[2.1, 0, 1, .5, .5, 1.8, 0],      # -> gt 1
                    [0.2, 0.1, 1, .5, .5, 1.8, 0],    # -> gt 0 (0.22 m)
                    [0.1, 0.0, 1, .5, .5, 1.8, 0],    # closer to gt 0, but the pair sum is worse
                    [9, 9, 1, .5, .5, 1.8, 0]], float)  # nothing within 0.5 m
    pairs = dict(match_boxes(det, gt, 0.5))
    assert set(pairs.values()) == {0, 1} and pairs[0] == 1 and 3 not in pairs
    assert match_boxes(det[:0], gt, 0.5) == [] and match_boxes(det, gt[:0], 0.5) == []
    assert match_boxes(det[3:], gt, 0.5) == []


def test_evaluate_with_detector_crops_reports_coverage(tmp_path, monkeypatch):
    import pipeline.detect as detect
    from pipeline.detect.pointpillars import Detections

    cfg = _cfg(tmp_path)
    pretrain(cfg, FakeDataset(4, seed=0))
    test = FakeDataset(3, seed=1)

    class Detector:
        """Finds person 0 of every frame (box shifted 10 cm) plus one false box; misses person 1."""

        def __call__(self, points, intensity=None):
            i = self.calls = getattr(self, "calls", -1) + 1
            box = test.frame(i).boxes[0] + np.array([0.1, 0, 0, 0, 0, 0, 0])
            return Detections(np.stack([box, [20, 20, 1, .5, .5, 1.8, 0]]), np.array([0.9, 0.8]))

    ckpt = tmp_path / "det.pt"
    cfg.detector_checkpoint = str(ckpt)
    with pytest.raises(ValueError, match="pose.detector_checkpoint"):
        evaluate(cfg, test)
    ckpt.write_bytes(b"stand-in: load_detector is replaced below")
    monkeypatch.setattr(detect, "load_detector", lambda path: Detector())
    table = evaluate(cfg, test)
    crops = table["config"]["crops"]
    assert crops["persons"] == 6 and crops["matched"] == 3 and crops["missed"] == 3
    assert crops["false_detections"] == 3 and crops["source"].startswith("detector")
    assert table["fused"]["count"] == 3 and table["dlt"]["count"] == 3


def test_training_reads_a_list_of_datasets(tmp_path, monkeypatch):
    import pipeline.pose.stage as stage

    monkeypatch.setattr(stage, "_open_dataset", lambda path: FakeDataset(2, seed=len(path)))
    cfg = PoseStageConfig.from_dict({"train_data": ["a/train", "bb/train"], "max_train_persons": 100})
    samples = stage.training_samples(cfg)
    assert len(samples) == 8                    # 2 datasets x 2 frames x 2 persons
    assert cfg.train_paths() == ["a/train", "bb/train"]
    with pytest.raises(ValueError, match="train_data"):
        PoseStageConfig.from_dict({"train_data": []})


def test_long_run_experiment_composes_to_a_valid_pose_config():
    from sim.params import compose_params
    import yaml

    params = yaml.safe_load(compose_params(["+experiment=pose_long"]))
    # the default study's target-rig splits (target_*) come along; they are never trained on
    own = [k for k in params["splits"] if not k.startswith("target_")]
    assert len(own) == 11 and params["splits"]["test"]["seed"] == 1000
    cfg = PoseStageConfig.from_dict(params["pose"])
    assert len(cfg.train_paths()) == 10 and cfg.train.epochs == 5 and cfg.max_train_persons >= 6000
    assert params["render"]["enabled"] is False
    # unseen test seed: no training split shares it
    assert all(s["seed"] != 1000 for k, s in params["splits"].items() if k != "test")


def test_init_dir_fine_tunes_from_another_runs_checkpoints(tmp_path):
    """pose.init_dir: each variant starts from <init_dir>/<variant>.pt (the panoptic in-rig run
    starts from the basketball weights); a missing file is one line naming it, before training."""
    import torch

    from pipeline.pose.train import load_estimator
    from sim.typed_config import ConfigError

    base = _cfg(tmp_path / "base")
    base.variants = ["fused"]
    pretrain(base, FakeDataset(3, seed=0))
    base_w = load_estimator(tmp_path / "base/pose/fused.pt").state_dict()

    def run(init_dir, lr):
        cfg = _cfg(tmp_path / f"ft_{bool(init_dir)}_{lr}")
        cfg.variants, cfg.init_dir, cfg.train.lr = ["fused"], init_dir, lr
        pretrain(cfg, FakeDataset(3, seed=2))
        return load_estimator(cfg.out_dir + "/fused.pt").state_dict()

    # a vanishing learning rate leaves the start weights: they were the base run's, not fresh ones
    tuned = run(str(tmp_path / "base/pose"), 1e-12)
    scratch = run("", 1e-12)
    weights = [k for k in base_w if k.endswith("weight")]

    def gap(w):
        return max(float((w[k] - base_w[k]).abs().max()) for k in weights)
    assert gap(tuned) < 1e-6
    assert gap(scratch) > 1e-4   # the base run moved away from the seeded fresh weights
    with pytest.raises(ConfigError, match="init_dir.*nowhere/fused.pt not found"):
        run(str(tmp_path / "nowhere"), 1e-3)
