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


def test_cli_sequence_writes_every_frame_resumes_and_pools_the_figures(tmp_path, capsys):
    """--frames all: each frame's poses are the single-frame run's, byte for byte; a frame without
    images (the example's frame 1) is skipped and listed; a rerun keeps the frames done; other
    settings are refused naming the setting; the comparison is pooled over the frames' joints."""
    from pipeline.pose2d.__main__ import main

    seq, single = tmp_path / "seq", tmp_path / "single"
    main([str(BASKETBALL), "--frames", "all", "--out", str(seq), "--compare-provided"])
    captured = capsys.readouterr()
    text = captured.out
    assert text.startswith("1 of 2 frames (0 kept from an earlier run), 3 persons")
    assert "note: 1 frames skipped (no image in any view): [1]" in captured.err
    pooled = dict(line.split(": ", 1) for line in text.splitlines() if line.startswith("pose2d_"))
    entry = json.loads((seq / "pose2d_frames" / "000000.json").read_text())
    assert not (seq / "pose2d_frames" / "000001.json").exists()
    assert float(pooled["pose2d_mean_px_vs_provided"]) == pytest.approx(entry["compared"]["mean_px"], abs=0.005)
    main([str(BASKETBALL), "--frame", "0", "--out", str(single), "--compare-provided"])
    assert pooled == dict(line.split(": ", 1) for line in capsys.readouterr().out.splitlines()
                          if line.startswith("pose2d_") and "ms_per" not in line)
    files = sorted(p.relative_to(seq) for p in (seq / "pose_2d_ped").rglob("*.json"))
    assert files == sorted(p.relative_to(single) for p in (single / "pose_2d_ped").rglob("*.json")) and files
    assert all((seq / f).read_bytes() == (single / f).read_bytes() for f in files)
    summary = json.loads((seq / "pose2d_summary.json").read_text())
    assert summary["frames"] == [0] and summary["persons"] == 3
    assert summary["frames_skipped"] == {"1": "no image in any view"}

    capsys.readouterr()
    main([str(BASKETBALL), "--frames", "all", "--out", str(seq)])
    assert capsys.readouterr().out.startswith("1 of 2 frames (1 kept from an earlier run)")
    with pytest.raises(SystemExit):
        main([str(BASKETBALL), "--frames", "0", "--out", str(seq), "--passes", "1"])
    assert "000000.json: written with other settings (passes = 2, this run 1)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(BASKETBALL), "--frames", "0-5", "--out", str(tmp_path / "x")])
    assert "has no frame 2 (2 frames, 0 to 1)" in capsys.readouterr().err


def test_infer_auto_over_a_sequence_keeps_frames_without_images(tmp_path, capsys):
    """--pose2d auto (the default) on the BasketBall example, whose frame 1 has no image and no
    2D pose: its persons are estimated from their clouds and their notes say why (it stopped the
    sequence: no image to estimate from); frame 0's are estimated from its images."""
    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.infer import main
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.train import save_checkpoint
    from pipeline.pose.volume import CubeConfig
    from pipeline.pose2d.source import NO_IMAGE_NOTE

    ck = tmp_path / "m.pt"
    save_checkpoint(ck, PoseEstimator(PoseModelConfig(name="fast", width=4), CubeConfig(grid=8)).eval(), None, 0, [])
    out = tmp_path / "poses"
    main(["--checkpoint", str(ck), "--licampose", str(BASKETBALL), "--frames", "all", "--out", str(out)])
    one = json.loads((out / "000001.json").read_text())
    assert [p["person_id"] for p in one["persons"]] == [1, 2, 3]
    assert all(NO_IMAGE_NOTE in p["note"] for p in one["persons"])
    zero = json.loads((out / "000000.json").read_text())
    assert not any(NO_IMAGE_NOTE in p["note"] for p in zero["persons"])
