"""The BlazePose estimator on the real LiCamPose example (skipped when ../shared is absent)."""
import json
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "shared" / "licampose_examples"
BASKETBALL = EXAMPLES / "BasketBall_example"
pytestmark = pytest.mark.skipif(not BASKETBALL.is_dir(), reason="../shared/licampose_examples absent")


@pytest.fixture(scope="module")
def frame():
    from pipeline.io.licampose import load_licampose

    return load_licampose(BASKETBALL)


@pytest.fixture(scope="module")
def estimator():
    from pipeline.pose2d import BlazePoseEstimator

    return BlazePoseEstimator(num_threads=2)


def test_estimator_on_the_real_crops_matches_the_provided_2d(frame, estimator):
    from pipeline.pose2d import Target, estimate_frame
    from pipeline.pose2d.compare import compare_2d
    from pipeline.pose2d.licampose import frame_images

    images = frame_images(BASKETBALL, frame)
    res = estimate_frame(estimator, images, frame.cameras, [Target(points=p) for p in frame.person_points])
    c = compare_2d(res.det2d[:1], frame.det2d[:1])     # person 001: ViTPose in all 4 views
    assert c["views"] == 4 and c["views_dropped"] == 0
    assert c["mean_px"] < 5.0 and c["pck10"] >= 0.9
    # every annotated player gets a pose in at least 3 of the 4 views, each view accounted for
    for p in range(3):
        assert sum(s.startswith("ok") for s in res.status[p]) >= 3
        assert all(s for s in res.status[p])
    again = estimate_frame(estimator, images, frame.cameras, [Target(points=p) for p in frame.person_points])
    assert np.array_equal(again.det2d, res.det2d, equal_nan=True)      # deterministic


def test_cli_writes_the_licampose_layout_and_prints_the_figures(tmp_path, capsys):
    from pipeline.io.licampose import read_pose_json
    from pipeline.pose2d.__main__ import main

    out = tmp_path / "est"
    main([str(BASKETBALL), "--out", str(out), "--compare-provided"])
    text = capsys.readouterr().out
    figures = dict(line.split(": ", 1) for line in text.splitlines() if line.startswith("pose2d_"))
    assert float(figures["pose2d_mean_px_vs_provided"]) < 5.0
    assert float(figures["pose2d_pck10_vs_provided"]) >= 0.9
    kp = read_pose_json(out / "pose_2d_ped" / "camera_2" / "000000_001.json")
    assert kp.shape == (15, 3) and (kp[:, 2] > 0).all()
    summary = json.loads((out / "pose2d_summary.json").read_text())
    assert [p["person_id"] for p in summary["persons"]] == [1, 2, 3]
    assert all(v["status"] for p in summary["persons"] for v in p["views"].values())


def test_cli_refuses_to_overwrite_the_input_folder(capsys):
    from pipeline.pose2d.__main__ import main

    with pytest.raises(SystemExit) as e:
        main([str(BASKETBALL), "--out", str(BASKETBALL)])
    assert e.value.code == 2 and "would be overwritten" in capsys.readouterr().err


def test_infer_uses_the_estimator_for_persons_without_2d(frame, estimator, tmp_path):
    import torch

    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.infer import main as infer_main
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.train import save_checkpoint
    from pipeline.pose.volume import CubeConfig
    from pipeline.pose2d.source import det2d_for_licampose

    det, notes = det2d_for_licampose(BASKETBALL, frame, "auto", estimator)
    assert np.array_equal(det[0], frame.det2d[0], equal_nan=True)            # provided ones kept
    assert not (frame.det2d[1:, ..., 2] > 0).any()
    assert ((det[1:, ..., 2] > 0).any(-1).sum(-1) >= 3).all()               # estimated for 002, 003
    assert notes == ["", "", ""]
    provided, _ = det2d_for_licampose(BASKETBALL, frame, "provided", estimator)
    assert provided is frame.det2d
    torch.manual_seed(0)
    ck = tmp_path / "fused.pt"
    save_checkpoint(ck, PoseEstimator(PoseModelConfig(name="fast", width=4), CubeConfig(grid=8)).eval(), None, 0, [])
    out = tmp_path / "poses.json"
    infer_main(["--checkpoint", str(ck), "--licampose", str(BASKETBALL), "--pose2d", "estimator", "--out", str(out)])
    doc = json.loads(out.read_text())
    assert doc["pose2d"] == "estimator" and [p["person_id"] for p in doc["persons"]] == [1, 2, 3]
    assert all(np.isfinite(np.array(p["joints15"])).all() for p in doc["persons"])
