"""Adaptation to unlabelled captures in the LiCamPose layout (pipeline.captures) and the
simulated-data exporter to that layout (pipeline.io.licampose_export): a copy of a simulated
target, read back through the capture path, gives the study's samples and weights bit for bit."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.captures import capture_samples, log_path, main as captures_main
from pipeline.adapt.data import TargetDataConfig, detector_boxes, target_samples
from pipeline.adapt.loop import AdaptConfig, adapt
from pipeline.io.licampose import load_licampose, licampose_frames
from pipeline.io.licampose_export import FALSE_POSITIVE_ID, export, main as export_main
from sim.dataset import DatasetError, SimDataset
from sim.errors import UserError
from tests.test_adapt_labelfree import digest, target_dir  # noqa: F401  (module fixture)
from tests.test_pipeline_bad_inputs import pose_ckpt

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "licampose_examples"


@pytest.fixture(scope="module")
def exported(target_dir, tmp_path_factory):  # noqa: F811
    out = tmp_path_factory.mktemp("exported") / "court"
    export(target_dir, out)
    return out


def _key(s):
    return (s.frame_index, s.person_id)


def test_export_writes_the_layout_and_reads_back_exactly(target_dir, exported):  # noqa: F811
    ds = SimDataset(target_dir)
    assert licampose_frames(exported) == list(range(len(ds)))
    fps = 0
    for i in range(len(ds)):
        lab = ds.frame(i, labels=True)
        fr = load_licampose(exported, i)
        assert fr.layout == "basketball"
        np.testing.assert_array_equal(fr.points, lab.points)              # binary PCD: exact
        np.testing.assert_array_equal(fr.intensity, lab.point_intensity)
        for a, b in zip(fr.cameras, lab.cameras):                          # the rig, sizes included
            np.testing.assert_array_equal(a.K, b.K)
            np.testing.assert_array_equal(a.R, b.R)
            np.testing.assert_array_equal(a.t, b.t)
            assert (a.width, a.height) == (b.width, b.height)
        people = [k for k, pid in enumerate(fr.person_ids) if pid < FALSE_POSITIVE_ID]
        assert [int(fr.person_ids[k]) for k in people] == [int(p) + 1 for p in lab.person_ids]
        for k, p in zip(people, range(len(lab.person_ids))):
            np.testing.assert_array_equal(fr.person_points[k], lab.points[lab.point_person == lab.person_ids[p]])
            seen = (lab.det2d[p, :, :, 2] > 0).any(-1)                      # every view with a joint
            np.testing.assert_array_equal(fr.det2d[k][seen], lab.det2d[p][seen])   # misses: NaN, score 0
            assert (fr.det2d[k][~seen][..., 2] == 0).all()
        fps += len(fr.person_ids) - len(people)
    assert fps > 0                           # the detection lists' false positives, with their own ids


def test_detect_path_on_the_copy_gives_the_study_samples_and_weights(target_dir, exported, tmp_path):  # noqa: F811
    """The capture path (detector + association on the pooled 2D poses) sees exactly what the
    study's label-free path sees in the simulated dataset: same persons, crops, cameras and
    2D links, in the same order; so the adapted weights are identical."""
    from pipeline.detect import ClusterDetector, DetectorConfig

    cfg = TargetDataConfig()
    a, ca = target_samples(SimDataset(target_dir), detector_boxes(ClusterDetector(DetectorConfig())), cfg)
    b, cb = capture_samples([exported], cfg, persons="detect", pose2d="provided")
    assert len(a) == len(b) >= 4 and [_key(s) for s in a] == [_key(s) for s in b]
    assert {k: cb[k] for k in ("frames", "boxes", "samples")} == {k: ca[k] for k in ("frames", "boxes", "samples")}
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.center, y.center)
        np.testing.assert_array_equal(x.points, y.points)
        np.testing.assert_array_equal(x.det2d, y.det2d)
        assert y.joints15 is None
    pre = pose_ckpt(tmp_path, grid=8)
    acfg = AdaptConfig(epochs=1, batch_size=2, lr=1e-3, progress=False)
    wa, _ = adapt(a, pre, tmp_path / "sim.pt", acfg)
    wb, _ = adapt(b, pre, tmp_path / "capture.pt", acfg)
    assert digest(wa) == digest(wb)


def test_clouds_path_uses_each_person_cloud_and_counts_the_rest(target_dir, exported):  # noqa: F811
    ds = SimDataset(target_dir)
    samples, counts = capture_samples([exported], TargetDataConfig(), pose2d="provided")
    assert counts["persons_from"] == {str(exported): "clouds"}
    # every true person seen in a view is used; the false positives (no cloud) are counted
    people = sum(int(((ds.frame(i, labels=True).det2d[..., 2] > 0).sum(-1) >= 4).any(-1).sum()) for i in range(len(ds)))
    assert len(samples) == people
    assert counts["boxes"] == len(samples) + counts.get("few_points", 0) + counts.get("no_detections", 0)
    assert counts["few_points"] > 0 and all(s.joints15 is None for s in samples)
    # with a scene cloud, the cube holds the scene's points around the person's cloud (its own
    # points and the floor under it), not the bare cloud
    for s in samples[:6]:
        fr = load_licampose(exported, s.frame_index)
        own = fr.person_points[list(fr.person_ids).index(s.person_id)]
        held = {tuple(x) for x in s.points}
        assert all(tuple(x) in held for x in own) and len(s.points) > len(own)


def test_inference_on_a_capture_crops_the_scene_around_each_cloud(exported, tmp_path):
    """pipeline.pose.infer --licampose places each cube as the captures path does (the scene's
    points in the box around the person's cloud); --bare-clouds keeps the clouds alone; a person
    without a cloud (a false positive's 2D poses) is still placed, by its triangulated 2D."""
    from pipeline.pose.infer import main as infer_main, person_samples

    fr = load_licampose(exported, 0)
    docs = {}
    for flag in ([], ["--bare-clouds"]):
        out = tmp_path / f"poses{len(flag)}.json"
        infer_main(["--checkpoint", str(pose_ckpt(tmp_path, "fused.pt")), "--licampose", str(exported),
                    "--frame", "0", "--pose2d", "provided", "--out", str(out), *flag])
        docs[len(flag)] = {p["person_id"]: p for p in json.loads(out.read_text())["persons"]}
    crop, bare = docs[0], docs[1]
    assert list(crop) == list(bare) == [int(i) for i in fr.person_ids]
    for k, pid in enumerate(fr.person_ids):
        own = len(fr.person_points[k])
        assert bare[int(pid)]["num_points"] == own
        assert crop[int(pid)]["num_points"] > own if own else crop[int(pid)]["num_points"] == 0
    samples, notes = person_samples(fr.points, fr.cameras, fr.det2d, person_points=fr.person_points,
                                    person_ids=fr.person_ids, crop_scene=True)
    empty = [k for k, c in enumerate(fr.person_points) if not len(c)]
    assert empty and all("triangulated" in notes[k] for k in empty if samples[k] is not None)
    for k, s in enumerate(samples):
        if s is not None and len(fr.person_points[k]):
            held = {tuple(x) for x in s.points}
            assert all(tuple(x) in held for x in fr.person_points[k])


def test_cli_adapts_resumes_and_repeats_in_fresh_processes(exported, tmp_path, capsys):
    pre = pose_ckpt(tmp_path, grid=8)
    out = tmp_path / "a" / "fused.pt"
    args = ["--checkpoint", pre, "--licampose", str(exported), "--out", str(out), "--epochs", "1",
            "--pose2d", "provided", "--frames", "0-2"]
    captures_main(args)
    line = capsys.readouterr().out
    log = json.loads(log_path(out).read_text())
    assert log["frames"] == 3 and log["used"] >= 2 and len(log["history"]) == 1
    assert f"adapt: {log['used']} persons (from clouds) of 3 frames in 1 folder(s)" in line
    assert 1.0 <= log["views_per_joint"] <= 5 and f"{log['views_per_joint']:.1f} views on average" in line
    first = out.read_bytes()
    captures_main(args)                                      # finished: resumed, nothing retrained
    assert out.read_bytes() == first
    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    digests = []
    for k in range(2):
        o = tmp_path / f"p{k}" / "fused.pt"
        run = subprocess.run([sys.executable, "-m", "pipeline.captures", *args[:4], "--out", str(o), *args[6:]],
                             cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-2000:]
        from pipeline.pose.train import load_estimator

        digests.append(digest(load_estimator(o)))
    from pipeline.pose.train import load_estimator

    assert digests[0] == digests[1] == digest(load_estimator(out))


def test_bad_inputs_are_one_line_errors(exported, tmp_path, capsys):
    lidar = pose_ckpt(tmp_path, name="lidar.pt", modality="lidar_only")
    fused = pose_ckpt(tmp_path)
    cases = [
        (["--checkpoint", lidar, "--licampose", str(exported), "--out", str(tmp_path / "x.pt")],
         "lidar_only network cannot adapt"),
        (["--checkpoint", str(tmp_path / "nope.pt"), "--licampose", str(exported), "--out", str(tmp_path / "x.pt")],
         "nope.pt not found"),
        (["--checkpoint", fused, "--licampose", str(exported), "--out", str(tmp_path / "x.pt"), "--frames", "0,999"],
         "frame 999 not found"),
        (["--checkpoint", fused, "--licampose", str(tmp_path), "--out", str(tmp_path / "x.pt")],
         "not a LiCamPose BasketBall or BasketBallSync folder"),
        (["--checkpoint", fused, "--licampose", str(exported), "--out", str(tmp_path / "x.pt"), "--frames", "a-b"],
         "--frames: expected"),
        # output paths: refused before any work (one used to fail after a whole epoch, with a traceback)
        (["--checkpoint", fused, "--licampose", str(exported), "--out", str(exported / "calibration.json" / "x.pt")],
         "calibration.json is a file, not a folder"),
        (["--checkpoint", fused, "--licampose", str(exported), "--out", str(tmp_path)], "is a folder, expected a file"),
        (["--checkpoint", fused, "--licampose", str(exported), "--out", fused], "is the --checkpoint itself"),
    ]
    for argv, message in cases:
        with pytest.raises(SystemExit) as e:
            captures_main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and message in err and err.count("\n") == 1, err
    # a folder whose persons have no 2D pose anywhere: nothing to adapt on, said with the counts
    bare = tmp_path / "bare"
    shutil.copytree(exported, bare)
    shutil.rmtree(bare / "pose_2d_ped")
    with pytest.raises(UserError, match=r"no person with a point cloud and 2D poses.*no_detections"):
        capture_samples([bare], TargetDataConfig(), pose2d="provided")
    cal = json.loads((bare / "calibration.json").read_text())
    cal["0"]["width"] = 0
    (bare / "calibration.json").write_text(json.dumps(cal))
    with pytest.raises(DatasetError, match=r"calibration.json: 0.width: must be a whole number of pixels"):
        load_licampose(bare, 0)
    with pytest.raises(UserError, match="already exists"):
        export(exported, exported)
    with pytest.raises(SystemExit):
        export_main([str(tmp_path / "no_dataset"), str(tmp_path / "new")])
    assert "error:" in capsys.readouterr().err


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/licampose_examples not present")
def test_real_basketball_example_adapts_and_labels_never_matter(tmp_path):
    """The real capture: frame 0 has person 001's provided 2D poses, persons 002-003 and frame 1
    have none; BasketBallSync with 3D joints added adapts to the same weights as without."""
    pre = pose_ckpt(tmp_path, grid=8)
    samples, counts = capture_samples([SHARED / "BasketBall_example"], TargetDataConfig(), pose2d="provided")
    assert [(s.frame_index, s.person_id) for s in samples] == [(0, 1)]
    assert counts["no_detections"] == 5 and counts["frames"] == 2
    sync = tmp_path / "sync"
    shutil.copytree(SHARED / "BasketBallSync_example", sync)
    cfg = AdaptConfig(epochs=1, batch_size=2, progress=False)
    plain, _ = capture_samples([sync], TargetDataConfig(), pose2d="provided")
    w0, _ = adapt(plain, pre, tmp_path / "w0.pt", cfg)
    rng = np.random.default_rng(0)
    for ped in (sync / "points_ped").iterdir():
        for t in range(4):
            (sync / "joints" / ped.name).mkdir(parents=True, exist_ok=True)
            np.savetxt(sync / "joints" / ped.name / f"joints_{t}.txt", rng.normal(size=(15, 3)))
    assert load_licampose(sync, 0).joints15 is not None        # the labels are there to be read
    labelled, _ = capture_samples([sync], TargetDataConfig(), pose2d="provided")
    w1, _ = adapt(labelled, pre, tmp_path / "w1.pt", cfg)
    assert digest(w0) == digest(w1) and all(s.joints15 is None for s in labelled)


def test_pose_json_score_zero_is_a_missing_joint(tmp_path):
    from pipeline.io.licampose import read_pose_json

    p = tmp_path / "p.json"
    p.write_text(json.dumps([[0.0, 0.0, 0.0]] + [[10.0, 20.0, 0.5]] * 14))
    d = read_pose_json(p)
    assert np.isnan(d[0, :2]).all() and d[0, 2] == 0 and (d[1:, 2] == 0.5).all()
    with pytest.raises(DatasetError, match="p.json: expected 15"):
        p.write_text(json.dumps([[1, 2, 3]]))
        read_pose_json(p)


def test_capture_placement_command_scores_both_placements(target_dir, tmp_path, capsys):  # noqa: F811
    from pipeline.analysis.capture_placement import main as placement_main

    out = tmp_path / "placement.json"
    placement_main(["--dataset", str(target_dir), "--checkpoint", pose_ckpt(tmp_path, "fused.pt"),
                    "--tta-views", "1", "--frames", "0-1", "--out", str(out)])
    res = json.loads(out.read_text())
    assert res["frames"] == 2 and res["clouds"]["persons"] == res["cloud_boxes"]["persons"] > 0
    assert res["cloud_boxes"]["mean_points"] > res["clouds"]["mean_points"]
    assert all(np.isfinite(res[p]["mpjpe"]) for p in ("clouds", "cloud_boxes"))
    assert "cloud_boxes:" in capsys.readouterr().out


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/licampose_examples not present")
def test_pose2d_estimator_on_a_real_capture_under_both_spellings(tmp_path, capsys):
    """`--pose2d estimate` (this CLI's documented word) raised a ValueError traceback from the 2D
    module, which says `estimator`: both spellings run the embedded BlazePose on the images, and
    every person of frame 0 gets 2D poses (only person 001 has provided ones)."""
    provided, _ = capture_samples([SHARED / "BasketBall_example"], TargetDataConfig(), pose2d="provided", frames=[0])
    estimated, counts = capture_samples([SHARED / "BasketBall_example"], TargetDataConfig(), pose2d="estimator",
                                        frames=[0])
    assert len(provided) == 1 and len(estimated) == 3 and counts.get("no_detections", 0) == 0
    alias, _ = capture_samples([SHARED / "BasketBall_example"], TargetDataConfig(), pose2d="estimate", frames=[0])
    assert all(np.array_equal(a.det2d, b.det2d, equal_nan=True) for a, b in zip(estimated, alias))
    pre = pose_ckpt(tmp_path, grid=8)
    captures_main(["--checkpoint", pre, "--licampose", str(SHARED / "BasketBall_example"), "--out",
                   str(tmp_path / "a" / "fused.pt"), "--pose2d", "estimate", "--epochs", "1", "--frames", "0"])
    assert "adapt: 3 persons (from clouds) of 1 frames" in capsys.readouterr().out


def test_the_persons_path_is_chosen_over_the_whole_folder(exported, tmp_path):  # noqa: F811
    """A folder with per-person clouds uses them (clouds) even when its first frame has none: the
    choice used to be made on the first frame, which sent the whole folder to the detector. In
    detect mode a frame without any cloud is counted, not passed over in silence."""
    folder = tmp_path / "f"
    shutil.copytree(exported, folder)
    for p in folder.glob("points_ped/000000_*.ply"):
        p.unlink()
    cfg = TargetDataConfig(min_points=1)
    _, counts = capture_samples([folder], cfg, pose2d="provided", frames=[0, 1])
    assert counts["persons_from"] == {str(folder): "clouds"}
    (folder / "points_pcd_roi" / "000001.pcd").unlink()
    for p in folder.glob("points_ped/*.ply"):
        p.unlink()
    _, counts = capture_samples([folder], cfg, pose2d="provided", frames=[0, 1])
    assert counts["persons_from"] == {str(folder): "detect"} and counts["frames_without_points"] == 1
