import json

import numpy as np
import pytest
import torch

from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.infer import estimate_poses, main, person_samples, render_overlay
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import detections_from_joints, synthetic_cameras, synthetic_points, synthetic_skeleton
from pipeline.pose.train import save_checkpoint
from pipeline.pose.volume import CubeConfig
from tests.simdata import tiny_dataset  # noqa: F401  (fixture)


def _frame(seed=0):
    rng = np.random.default_rng(seed)
    joints = np.stack([synthetic_skeleton(rng, root_xy=xy) for xy in ((-1.5, 0.0), (1.5, 0.3), (0.0, 2.0))])
    cams = synthetic_cameras([0.0, 0.0, 1.0], n_views=3, radius=9.0, rng=rng)
    clouds = [synthetic_points(j, rng, 150) for j in joints]
    det = np.stack([detections_from_joints(j, cams, rng) for j in joints])
    lo, hi = joints.min(1) - 0.1, joints.max(1) + 0.1
    boxes = np.concatenate([(lo + hi) / 2, hi - lo, np.zeros((3, 1))], 1)
    return joints, cams, clouds, det, boxes


def _estimator():
    torch.manual_seed(0)
    return PoseEstimator(PoseModelConfig(name="fast", width=4), CubeConfig(grid=8)).eval()


def test_every_person_gets_a_pose_and_entropy_including_bad_input():
    joints, cams, clouds, det, boxes = _frame()
    det[0, 1] = np.nan            # person 0: no detection in view 1
    det[0, 1, :, 2] = 0
    det[1, 0, 3:6] = [-500.0, 20.0, 0.9]   # person 1: out-of-image keypoints
    det[1, 2, 7] = [np.nan, np.nan, 0.8]   # and a NaN one
    clouds[2] = np.zeros((0, 3))           # person 2: no LiDAR points
    poses = estimate_poses(_estimator(), None, cams, det, person_points=clouds, boxes=boxes, person_ids=[7, 8, 9])
    assert [p.person_id for p in poses] == [7, 8, 9]
    for p in poses:
        assert p.joints.shape == (15, 3) and np.isfinite(p.joints).all()
        assert p.entropy.shape == (15,) and (p.entropy >= 0).all()
        assert np.abs(p.joints - p.center).max() <= 1.0 + 1e-6
    assert poses[2].num_points == 0 and "camera evidence only" in poses[2].note
    assert np.allclose(poses[2].center, boxes[2, :3])    # falls back on the box centre
    assert poses[0].note == poses[1].note == ""
    det[0, :, :, 2] = 0                    # person 0: no 2D pose in any view
    poses = estimate_poses(_estimator(), None, cams, det, person_points=clouds, boxes=boxes, person_ids=[7, 8, 9])
    assert np.isfinite(poses[0].joints).all() and poses[0].note == "no 2D pose in any view: LiDAR evidence only"


def test_a_person_without_a_complete_label_is_left_out_of_the_metrics_and_listed():
    from types import SimpleNamespace

    from pipeline.pose.infer import FrameResult, frame_document

    joints, cams, clouds, det, boxes = _frame()
    poses = estimate_poses(_estimator(), None, cams, det, person_points=clouds, boxes=boxes, person_ids=[7, 8, 9])
    labels = joints.copy()
    labels[1, 4] = np.nan
    res = FrameResult(poses, det, cams, [], labels, [], "provided")
    doc = frame_document(0, SimpleNamespace(checkpoint="m.pt", pose2d="provided"), res)
    assert doc["persons_without_labels"] == [8] and doc["metrics"]["count"] == 2
    res.labels = joints
    assert "persons_without_labels" not in frame_document(0, SimpleNamespace(checkpoint="m.pt", pose2d="provided"), res)


def test_without_points_or_boxes_the_cube_is_placed_by_triangulation():
    joints, cams, clouds, det, boxes = _frame(1)
    samples, notes = person_samples(None, cams, det)
    for s, j, n in zip(samples, joints, notes):
        assert "triangulated" in n
        assert np.linalg.norm(s.center - (j.min(0) + j.max(0)) / 2) < 0.1
    det[1] = np.nan
    det[1, ..., 2] = 0
    poses = estimate_poses(_estimator(), None, cams, det)
    assert np.isnan(poses[1].joints).all() and "cannot place" in poses[1].note
    assert np.isfinite(poses[0].joints).all()


def test_boxes_crop_the_scene_cloud():
    joints, cams, clouds, det, boxes = _frame(2)
    scene = np.concatenate(clouds)
    poses = estimate_poses(_estimator(), scene, cams, det, boxes=boxes)
    assert [p.num_points for p in poses] == [len(c) for c in clouds]


def test_bad_shapes_raise():
    joints, cams, clouds, det, boxes = _frame()
    with pytest.raises(ValueError, match="det2d"):
        estimate_poses(_estimator(), None, cams, det[:, :2])
    with pytest.raises(ValueError, match="boxes"):
        estimate_poses(_estimator(), None, cams, det, boxes=boxes[:2])


def test_cli_on_a_licampose_folder_and_overlay(tmp_path, monkeypatch):
    from pathlib import Path
    ex = Path(__file__).resolve().parents[1].parent / "shared" / "licampose_examples" / "BasketBall_example"
    if not ex.is_dir():
        pytest.skip("../shared/licampose_examples absent")
    est = _estimator()
    ck = tmp_path / "fused.pt"
    save_checkpoint(ck, est, None, 0, [])
    out = tmp_path / "poses.json"
    main(["--checkpoint", str(ck), "--licampose", str(ex), "--out", str(out), "--pose2d", "provided"])
    doc = json.loads(out.read_text())
    assert [p["person_id"] for p in doc["persons"]] == [1, 2, 3]
    # persons 2 and 3 have clouds but no 2D poses: LiDAR evidence only, still a pose
    assert all(np.isfinite(np.array(p["joints15"])).all() for p in doc["persons"])
    # the label-free bone check: counted from the joints, summed over the persons
    from sim.skeleton import BONES15
    for p in doc["persons"]:
        j = np.array(p["joints15"])
        L = [np.linalg.norm(j[a] - j[b]) for a, b in BONES15]
        assert p["bones_in_range"] == sum(0.05 <= x <= 0.7 for x in L) and p["bones"] == 14
    assert doc["bones_in_range"] == f"{sum(p['bones_in_range'] for p in doc['persons'])} of 42"
    from pipeline.io.licampose import load_licampose
    fr = load_licampose(ex)
    poses = estimate_poses(est, None, fr.cameras, fr.det2d[:1], person_points=fr.person_points[:1])
    pic = render_overlay([None] * 4, fr.cameras, poses, tmp_path / "o.png", det2d=fr.det2d[:1], width=256)
    assert pic.is_file()


def test_cli_scores_poses_when_labels_exist(tmp_path):
    import shutil
    from pathlib import Path
    ex = Path(__file__).resolve().parents[1].parent / "shared" / "licampose_examples" / "BasketBallSync_example"
    if not ex.is_dir():
        pytest.skip("../shared/licampose_examples absent")
    root = tmp_path / "sync"
    shutil.copytree(ex, root)
    from pipeline.io.licampose import load_licampose
    pts = load_licampose(root).person_points[0]
    (root / "joints" / "0").mkdir(parents=True)
    gt = np.tile(pts.mean(0), (15, 1))
    np.savetxt(root / "joints" / "0" / "joints_0.txt", gt[:, [0, 2, 1]])
    ck = tmp_path / "m.pt"
    save_checkpoint(ck, _estimator(), None, 0, [])
    out = tmp_path / "p.json"
    main(["--checkpoint", str(ck), "--licampose", str(root), "--out", str(out), "--pose2d", "provided"])
    doc = json.loads(out.read_text())
    assert doc["metrics"]["count"] == 1 and doc["metrics"]["mpjpe"] > 0
    est_joints = np.array(doc["persons"][0]["joints15"])
    assert doc["metrics"]["mpjpe"] == pytest.approx(1000 * np.linalg.norm(est_joints - gt, axis=1).mean(), rel=1e-3)


def _sequence_folder(tmp_path, frames=4):
    """A synthetic BasketBall-layout sequence, plus one frame holding only a scene cloud."""
    from pipeline.io.licampose_bench import write_sequence
    from pipeline.io.licampose_export import write_pcd

    root = tmp_path / "seq"
    write_sequence(root, frames, persons=2, views=2)
    write_pcd(root / "points_pcd_roi" / f"{frames:06d}.pcd", np.random.default_rng(1).normal(size=(50, 3)), np.zeros(50))
    return root


def test_cli_infers_a_sequence_resumes_and_refuses_another_run(tmp_path, capsys):
    """--frames: one file a frame (each the single-frame CLI's document) and a summary; a rerun into
    the same folder, in a fresh process after a frame file was lost, keeps the frames done and
    writes the same bytes; a run with other settings is refused, naming the setting."""
    import subprocess
    import sys

    root = _sequence_folder(tmp_path)
    ck = tmp_path / "m.pt"
    save_checkpoint(ck, _estimator(), None, 0, [])
    out = tmp_path / "poses"
    args = ["--checkpoint", str(ck), "--licampose", str(root), "--pose2d", "provided"]
    main(args + ["--frames", "all", "--out", str(out)])
    files = sorted(p.name for p in out.iterdir())
    assert files == [f"{t:06d}.json" for t in range(5)] + ["summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 5 and summary["persons"] == 8 and summary["frames_without_persons"] == 1
    assert summary["persons_not_placed"] == 0 and summary["bones_in_range"].endswith(" of 112")
    for t in (0, 3):
        single = tmp_path / f"single{t}.json"
        main(args + ["--frame", str(t), "--out", str(single)])
        doc = json.loads((out / f"{t:06d}.json").read_text())
        assert doc.pop("run") == summary["run"] and len(doc.pop("inputs")) == 64 and doc.pop("code") == summary["code"]
        assert doc == json.loads(single.read_text())
    assert json.loads((out / "000004.json").read_text())["persons"] == []

    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "000002.json").unlink()
    r = subprocess.run([sys.executable, "-m", "pipeline.pose.infer", *args, "--frames", "all", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "4 of 5 frames were already in" in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before

    def error(argv):
        with pytest.raises(SystemExit):
            main(args + argv)
        return capsys.readouterr().err

    capsys.readouterr()
    assert "000000.json: written by another run (tta_views = 1, this run 2)" in error(
        ["--frames", "0-1", "--out", str(out), "--tta-views", "2"])
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert "seq has no frame 5 (5 frames, 0 to 4)" in error(["--frames", "3-9", "--out", str(tmp_path / "other")])
    assert not (tmp_path / "other").exists()
    assert "--frames: give --out" in error(["--frames", "all"])
    (tmp_path / "afile").write_text("x")
    assert "afile: is a file, expected a folder" in error(["--frames", "all", "--out", str(tmp_path / "afile")])


def test_cli_sequence_on_simulated_data_pools_the_frames_metrics(tmp_path, tiny_dataset):  # noqa: F811
    ck = tmp_path / "m.pt"
    save_checkpoint(ck, _estimator(), None, 0, [])
    out = tmp_path / "poses"
    main(["--checkpoint", str(ck), "--sim", str(tiny_dataset), "--frames", "all", "--out", str(out),
          "--render", str(tmp_path / "overlays")])
    summary = json.loads((out / "summary.json").read_text())
    docs = [json.loads((out / f"{t:06d}.json").read_text()) for t in range(4)]
    n = sum(d["metrics"]["count"] for d in docs)
    assert summary["metrics"]["count"] == n == summary["persons"] == 8
    assert summary["metrics"]["mpjpe"] == pytest.approx(sum(d["metrics"]["mpjpe"] * d["metrics"]["count"] for d in docs) / n)
    assert sorted(p.name for p in (tmp_path / "overlays").iterdir()) == [f"{t:06d}.jpg" for t in range(4)]


def test_a_frame_the_source_lacks_is_one_line(tmp_path, tiny_dataset, capsys):  # noqa: F811
    from pipeline.io.licampose_bench import write_sequence

    ck = tmp_path / "m.pt"
    save_checkpoint(ck, _estimator(), None, 0, [])
    root = tmp_path / "seq"
    write_sequence(root, 2, persons=1, views=2)
    for source, frame, message in ((["--sim", str(tiny_dataset)], "4", "--frame 4: "), (["--sim", str(tiny_dataset)], "-1", "--frame -1: "),
                                   (["--licampose", str(root)], "7", "frame 7 not found (2 frames, 0 to 1")):
        with pytest.raises(SystemExit):
            main(["--checkpoint", str(ck), *source, "--frame", frame])
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1


def _one_person_sequence(tmp_path, frames: int):
    """A LiCamPose folder of `frames` frames (one person, two views) and the infer arguments that
    estimate it with an untrained checkpoint from its provided 2D poses."""
    from pipeline.io.licampose_bench import write_sequence

    root = tmp_path / "seq"
    write_sequence(root, frames, persons=1, views=2)
    ck = tmp_path / "m.pt"
    save_checkpoint(ck, _estimator(), None, 0, [])
    return root, ["--checkpoint", str(ck), "--licampose", str(root), "--pose2d", "provided"]


def test_sequence_folder_guards(tmp_path, capsys):
    """A frame whose input files changed is estimated again; a folder holding another run's frames
    (even other frames than this run's) or files this command did not write is refused before any
    work; outputs inside the input folder are refused; the summary covers every frame of the
    folder; --frames lists each frame once."""
    import os

    from pipeline.cli import parse_frames

    root, args = _one_person_sequence(tmp_path, 3)
    out = tmp_path / "poses"

    def error(argv):
        with pytest.raises(SystemExit):
            main(args + argv)
        return capsys.readouterr().err

    main(args + ["--frames", "0-1", "--out", str(out)])
    first = (out / "000001.json").read_bytes()
    pose = root / "pose_2d_ped" / "camera_0" / "000001_001.json"
    kp = json.loads(pose.read_text())
    pose.write_text(json.dumps([[u + 40.0, v, s] for u, v, s in kp]))
    os.utime(pose, ns=(os.stat(pose).st_atime_ns, os.stat(pose).st_mtime_ns + 10**9))
    capsys.readouterr()
    main(args + ["--frames", "2", "--out", str(out)])       # another frame: the folder's summary covers all
    assert json.loads((out / "summary.json").read_text())["frames"] == 3
    assert "holds 3 frames of this run" in capsys.readouterr().err
    main(args + ["--frames", "all", "--out", str(out)])
    err = capsys.readouterr().err
    assert "2 of 3 frames were already in" in err and "1 frames estimated again: their input files changed" in err
    assert (out / "000001.json").read_bytes() != first

    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "written by another run (tta_views = 1, this run 2)" in error(
        ["--frames", "2", "--out", str(out), "--tta-views", "2"])      # frame 2 alone would not overlap
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "000000.json").write_text("[1, 2, 3]")
    assert "000000.json: not a document of pipeline.pose.infer" in error(["--frames", "0", "--out", str(mine)])
    (mine / "000000.json").unlink()
    (mine / "summary.json").write_text('{"mine": 1}')
    assert "summary.json: not a document of pipeline.pose.infer" in error(["--frames", "0", "--out", str(mine)])
    assert json.loads((mine / "summary.json").read_text()) == {"mine": 1}
    assert "inside the input folder" in error(["--frames", "0", "--out", str(root / "poses")])
    assert "inside the input folder" in error(["--frames", "0", "--out", str(out), "--render", str(root / "images")])
    assert "inside the input folder" in error(["--frame", "0", "--out", str(root / "p.json")])
    assert parse_frames("0-2,1") == [0, 1, 2] and parse_frames("5,0") == [0, 5]


def test_frames_written_by_other_code_are_estimated_again(tmp_path, capsys):
    """After an upgrade (other sources, torch or numpy), a rerun into the same folder estimates the
    frames of its selection again instead of keeping the old code's beside the new; frames outside
    the selection that other code wrote (or a version that recorded no code) are left out of the
    summary and named."""
    from pipeline.pose.infer import code_identity

    _, args = _one_person_sequence(tmp_path, 4)
    out = tmp_path / "poses"
    main(args + ["--frames", "all", "--out", str(out)])
    code = code_identity()
    assert code["toolkit"] == "0.1.0" and len(code["sources_sha256"]) == 64 and code["torch"] and code["numpy"]
    assert json.loads((out / "summary.json").read_text())["code"] == code
    before = {t: (out / f"{t:06d}.json").read_bytes() for t in range(4)}
    for t, change in ((0, {"torch": "2.0.0"}), (1, {"sources_sha256": "0" * 64}), (3, None)):
        doc = json.loads(before[t])
        if change is None:
            del doc["code"]            # written before frames recorded their code
        else:
            doc["code"] = {**doc["code"], **change}
        (out / f"{t:06d}.json").write_text(json.dumps(doc))
    capsys.readouterr()
    main(args + ["--frames", "0-2", "--out", str(out)])
    err = capsys.readouterr().err
    assert "1 of 3 frames were already in" in err
    assert "2 frames estimated again: they were written by other code" in err
    assert "1 frames of " in err and "(3) were written by other code and are left out of summary.json; " \
        "estimate them again with --frames 3" in err
    for t in range(3):          # the same code and inputs as the first run: the same bytes
        assert (out / f"{t:06d}.json").read_bytes() == before[t]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 3 and summary["last_frame"] == 2 and summary["code"] == code
    main(args + ["--frames", "3", "--out", str(out)])
    assert (out / "000003.json").read_bytes() == before[3]
    assert json.loads((out / "summary.json").read_text())["frames"] == 4


def test_select_frames():
    """--frames of infer and pose2d: 'all' is the source's frames; a spec must name frames it holds."""
    from pipeline.cli import select_frames
    from sim.dataset import DatasetError

    assert select_frames(" all ", [2, 4, 9], "seq") == [2, 4, 9]
    assert select_frames("9,2", [2, 4, 9], "seq") == [2, 9]
    with pytest.raises(DatasetError, match=r"--frames: seq has no frame 3 \(3 frames, 2 to 9\)"):
        select_frames("2-4", [2, 4, 9], "seq")
    with pytest.raises(DatasetError, match="--frames: seq holds no frames"):
        select_frames("all", [], "seq")


def test_a_file_gone_during_a_sequence_is_one_line(tmp_path):
    from pipeline.io.licampose import LiCamPoseFolder
    from pipeline.io.licampose_bench import write_sequence
    from pipeline.pose.infer import files_digest
    from sim.dataset import DatasetError

    root = tmp_path / "seq"
    write_sequence(root, 2, persons=1, views=1)
    folder = LiCamPoseFolder(root)
    assert len(files_digest(folder.frame_files(1))) == 64
    (root / "points_ped" / "000001_001.ply").unlink()          # after the folder was listed
    with pytest.raises(DatasetError, match=r"000001_001.ply: No such file or directory \(it was in the folder"):
        files_digest(folder.frame_files(1))
