"""A user's own rig and data, where they differ from the presets (session 22's audit): rigs
without cameras or without LiDAR, networks given a person they have no input for, damaged
scene clouds (empty, NaN rows), a view whose image is missing, and the captures CLI's detector
settings. Each case either works, or stops with one line naming the cause, or takes a
documented fallback with a warning; nothing is dropped silently."""
from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.detect.__main__ import main as detect_main
from pipeline.io.licampose import load_licampose
from pipeline.io.licampose_export import write_pcd
from pipeline.pose.infer import estimate_poses, main as infer_main
from pipeline.pose.train import load_estimator
from sim.errors import UserError
from tests.simdata import tiny_dataset  # noqa: F401  (session fixture)
from tests.test_pipeline_bad_inputs import PLY_HEAD, basketball, calibration, pose_ckpt, write

# two LiDAR nodes and no camera (a rig the presets do not have); nodes given whole, since Hydra
# cannot override one list element
LIDAR_ONLY = ("rig.nodes=[{name:n0,position:[6.0,0.0,2.2],target:[0.0,0.0,0.9],camera:null},"
              "{name:n1,position:[-3.0,5.2,2.2],target:[0.0,0.0,0.9],camera:null}]")


@pytest.fixture(scope="module")
def lidar_only_dataset(tmp_path_factory):
    from sim.generate import generate_dataset
    from tests.simdata import tiny_config

    out = tmp_path_factory.mktemp("lidar_only") / "ds"
    return Path(generate_dataset(tiny_config(LIDAR_ONLY, "frames=1", "render.enabled=false"), out=out))


def one_line_error(capsys, call) -> str:
    with pytest.raises(SystemExit) as e:
        call()
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert e.value.code == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# --- detection CLI: an empty cloud is nobody, as the library says ------------------------------------
@pytest.mark.parametrize("rows, said", [("", "the cloud holds no points"),
                                        ("nan 0 1\ninf 0 1\n", "no finite points (all 2")])
def test_detect_cli_on_an_empty_cloud_reports_nobody(tmp_path, capsys, rows, said):
    cloud = write(tmp_path / "c.ply", PLY_HEAD.format(n=rows.count("\n")) + rows)
    assert detect_main([str(cloud), "--auto-range", "--json", str(tmp_path / "b.json")]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("0 people in") and f"warning: {cloud}: {said}" in err
    assert json.loads((tmp_path / "b.json").read_text())["boxes"] == []


# --- LiCamPose folders: damaged clouds -----------------------------------------------------------
def scene(root: Path, points) -> Path:
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    path = root / "points_pcd_roi" / "000000.pcd"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_pcd(path, pts, np.ones(len(pts)))
    return path


def test_nan_rows_of_a_cloud_are_dropped_with_a_warning_naming_the_file(tmp_path):
    root = Path(basketball(tmp_path))
    good = np.random.default_rng(0).uniform([-1, -1, 0], [1, 1, 1.8], (40, 3))
    pcd = scene(root, np.vstack([good, np.full((7, 3), np.nan)]))
    write(root / "points_ped" / "000000_001.ply", PLY_HEAD.format(n=3) + "0 0 1\nnan 0 1\n0.1 0 1.2\n")
    with pytest.warns(RuntimeWarning) as caught:
        fr = load_licampose(root)
    said = [str(w.message) for w in caught]
    assert any(f"{pcd}: dropped 7 of 47 points" in m for m in said), said
    assert any("000000_001.ply: dropped 1 of 3 points" in m for m in said), said
    assert fr.points.shape == (40, 3) and np.isfinite(fr.points).all() and len(fr.intensity) == 40
    assert fr.person_points[0].shape == (2, 3) and fr.meta["scene_cloud"]


def test_an_empty_scene_cloud_falls_back_to_the_person_clouds(tmp_path):
    from pipeline.pose2d.licampose import detector_for

    root = Path(basketball(tmp_path))
    pcd = scene(root, np.zeros((0, 3)))
    with pytest.warns(RuntimeWarning, match=f"{pcd}: the scene cloud holds no points; using the per-person"):
        fr = load_licampose(root)
    assert not fr.meta["scene_cloud"] and len(fr.points) == 2 and fr.intensity is None
    fr.points = np.zeros((0, 3))          # no cloud at all: the 2D estimator's detector says so
    with pytest.raises(UserError, match="frame 0: no point cloud to detect persons in"):
        detector_for(fr)


def test_non_finite_2d_joints_are_read_as_missing_with_a_warning(tmp_path):
    root = Path(basketball(tmp_path))
    js = root / "pose_2d_ped" / "camera_1" / "000000_001.json"
    pose = json.loads(js.read_text())
    pose[3][2] = float("nan")
    pose[4][0] = float("inf")
    js.write_text(json.dumps(pose))
    with pytest.warns(RuntimeWarning, match=r"000000_001.json: 2 joint\(s\) with a non-finite u, v or score"):
        fr = load_licampose(root)
    assert (fr.det2d[0, 1, [3, 4], 2] == 0).all() and np.isnan(fr.det2d[0, 1, [3, 4], :2]).all()
    assert (fr.det2d[0, 1, 5:, 2] > 0).all()


# --- networks given a person they have no input for --------------------------------------------------
def test_a_person_without_the_networks_input_is_listed_not_estimated(tmp_path):
    """Person 0: points and 2D poses; 1: 2D poses in three views, no points; 2: points, no 2D."""
    from pipeline.io.licampose import cameras_from_calibration

    cams = cameras_from_calibration(write(tmp_path / "c.json", json.dumps(calibration(3))))
    joints = np.array([0.0, 0.0, 1.0]) + np.random.default_rng(1).uniform(-0.3, 0.3, (15, 3))
    seen = np.stack([np.column_stack([c.project(joints)[0], np.full(15, 0.9)]) for c in cams])
    unseen = np.full_like(seen, np.nan)
    unseen[..., 2] = 0.0
    det = np.stack([seen, seen, unseen])
    cloud = joints + 0.01
    clouds = [cloud, np.zeros((0, 3)), cloud + [1.0, 0.0, 0.0]]
    expect = {"fused": [True, True, True], "lidar_only": [True, False, True], "camera_only": [True, True, False]}
    for modality, estimated in expect.items():
        est = load_estimator(pose_ckpt(tmp_path, f"{modality}.pt", modality=modality))
        poses = estimate_poses(est, None, cams, det, person_points=clouds)
        assert [bool(np.isfinite(p.joints).all()) for p in poses] == estimated, modality
        for p, ok in zip(poses, estimated):
            if not ok:
                assert p.note.startswith("cannot estimate: no ") and f"the {modality} network's only input" in p.note
    # a person with neither, for the fused network
    poses = estimate_poses(load_estimator(pose_ckpt(tmp_path, "f.pt")), None, cams, unseen[None],
                           boxes=np.array([[0.0, 0.0, 1.0, 0.6, 0.6, 1.8, 0.0]]))
    assert not np.isfinite(poses[0].joints).all()
    assert poses[0].note == "cannot estimate: no LiDAR points and no 2D pose in any view"


def test_a_rig_without_cameras(lidar_only_dataset, tmp_path, capsys):
    """The lidar_only network runs on it with the default --pose2d (nothing to estimate 2D poses
    on); a camera_only one is refused in one line; a fused one goes on and says so; the LiCamPose
    exporter, whose layout needs a calibrated view, refuses in one line and leaves nothing."""
    from pipeline.io.licampose_export import main as export_main

    ds = str(lidar_only_dataset)
    out = tmp_path / "p.json"
    infer_main(["--checkpoint", pose_ckpt(tmp_path, "l.pt", modality="lidar_only"), "--sim", ds, "--out", str(out)])
    doc = json.loads(out.read_text())
    assert doc["persons"] and all(np.isfinite(p["joints15"]).all() for p in doc["persons"]), doc
    capsys.readouterr()
    cam = pose_ckpt(tmp_path, "c.pt", modality="camera_only")
    line = one_line_error(capsys, lambda: infer_main(["--checkpoint", cam, "--sim", ds]))
    assert "c.pt: a camera_only network, and" in line and "has no camera" in line
    infer_main(["--checkpoint", pose_ckpt(tmp_path, "f.pt"), "--sim", ds, "--out", str(out)])
    assert "has no camera: the fused network gets LiDAR evidence only" in capsys.readouterr().err
    line = one_line_error(capsys, lambda: export_main([ds, str(tmp_path / "lc")]))
    assert "the rig has no camera" in line and not (tmp_path / "lc").exists()
    assert not (tmp_path / "lc.tmp").exists()


# --- the captures CLI ------------------------------------------------------------------------
def test_captures_take_the_detect_section_of_params(tmp_path, capsys):
    from pipeline.captures import capture_detector, main as captures_main
    from pipeline.detect import DetectorConfig

    root = basketball(tmp_path)
    bad = write(tmp_path / "params.yaml", "detect:\n  score_threshold: high\n")
    line = one_line_error(capsys, lambda: captures_main([
        "--checkpoint", pose_ckpt(tmp_path), "--licampose", root, "--params", str(bad),
        "--out", str(tmp_path / "a" / "f.pt")]))
    assert "detect.score_threshold: expected a number" in line and not (tmp_path / "a").exists()
    cfg = DetectorConfig.from_dict({"cluster": {"cluster_radius": 0.4}})
    det = capture_detector(np.array([-2.0, -2.0, 0.0]), np.array([2.0, 2.0, 2.0]), None, cfg)
    assert det.cfg.cluster.cluster_radius == 0.4


def test_captures_on_a_rig_without_lidar_say_why(tmp_path, capsys):
    from pipeline.captures import main as captures_main

    root = Path(basketball(tmp_path))
    write(root / "points_ped" / "000000_001.ply", PLY_HEAD.format(n=0))      # no LiDAR point on anyone
    line = one_line_error(capsys, lambda: captures_main([
        "--checkpoint", pose_ckpt(tmp_path), "--licampose", str(root), "--persons", "clouds",
        "--out", str(tmp_path / "a" / "f.pt")]))
    assert "none of its 1 persons has a LiDAR point cloud" in line and "pose.adapt.min_points" in line


def test_export_writes_no_cloud_for_a_person_without_points(tiny_dataset, tmp_path, capsys):  # noqa: F811
    from pipeline.io.licampose_export import export
    from sim.dataset import SimDataset

    ds = SimDataset(tiny_dataset)
    counts = export(tiny_dataset, tmp_path / "lc")
    plys = list((tmp_path / "lc" / "points_ped").glob("*.ply"))
    persons = sum(len(ds.frame(i, labels=True).person_ids) for i in range(len(ds)))
    assert counts["persons"] == len(plys) and counts["persons"] + counts["no_points"] == persons
    with warnings.catch_warnings():
        warnings.simplefilter("error")    # nothing to drop or fall back on in a clean export
        fr = load_licampose(tmp_path / "lc")
    assert len(fr.person_ids) and fr.meta["scene_cloud"]


def test_captures_adapt_the_camera_only_network_on_a_rig_without_lidar(tmp_path, capsys):
    """No cloud anywhere: the camera_only network's persons are placed by their triangulated 2D
    poses (counted), and it adapts; the fused network is refused with the reason."""
    from pipeline.captures import main as captures_main
    from pipeline.io.licampose import cameras_from_calibration

    root = tmp_path / "cams_only"
    write(root / "calibration.json", json.dumps(calibration(3)))
    cams = cameras_from_calibration(root / "calibration.json")
    rng = np.random.default_rng(4)
    for t in range(2):
        for pid, x in ((1, -0.8), (2, 0.8)):
            joints = np.array([x, 0.0, 1.0]) + rng.uniform(-0.3, 0.3, (15, 3)) * [1, 1, 2.5]
            for v, cam in enumerate(cams):
                uv = cam.project(joints)[0]
                write(root / "pose_2d_ped" / f"camera_{v}" / f"{t:06d}_{pid:03d}.json",
                      json.dumps(np.column_stack([uv, np.full(15, 0.9)]).tolist()))
    out = tmp_path / "a" / "camera_only.pt"
    captures_main(["--checkpoint", pose_ckpt(tmp_path, "c.pt", modality="camera_only"), "--licampose", str(root),
                   "--epochs", "1", "--out", str(out)])
    log = json.loads((out.parent / "camera_only_log.json").read_text())
    assert log["placed_by_2d"] == 4 and log["used"] == 4 and log.get("few_points", 0) == 0
    assert log["persons_from"] == {str(root): "clouds"} and out.is_file()
    assert "4 placed by their triangulated 2D poses" in capsys.readouterr().out
    line = one_line_error(capsys, lambda: captures_main([
        "--checkpoint", pose_ckpt(tmp_path), "--licampose", str(root), "--persons", "clouds",
        "--out", str(tmp_path / "b" / "f.pt")]))
    assert "none of its 4 persons has a LiDAR point cloud" in line and "camera_only network" in line


def test_camera_only_rig_analysis_runs_the_captures_path_end_to_end(tmp_path, monkeypatch):
    """pipeline.analysis.camera_only_rig (tiny): the rig is simulated without any LiDAR, adapted
    through the LiCamPose export and the captures path, and both networks are scored on the same
    test persons, placed by their 2D poses."""
    import yaml

    from pipeline.analysis import camera_only_rig as cor
    from sim.dataset import SimDataset

    ds = SimDataset(cor.without_lidar("panoptic", tmp_path / "one", seed=0, frames=1))
    fr = ds.frame(0, labels=True)
    assert len(fr.points) == 0 and len(fr.cameras) == 5 and (fr.det2d[..., 2] > 0).any()
    pose_ckpt(tmp_path / "pose", "camera_only.pt", modality="camera_only")
    params = write(tmp_path / "params.yaml", yaml.safe_dump({
        "pose": {"model": "fast", "width": 4, "cube": {"grid": 8}, "out_dir": str(tmp_path / "pose"),
                 "adapt": {"epochs": 1}}}))
    monkeypatch.setattr(cor, "ADAPT_SEEDS", (2000,))
    monkeypatch.setattr(cor, "FRAMES", 2)
    res = cor.run(str(params), "panoptic")
    assert res["adapt_counts"]["placed_by_2d"] > 0 and res["adapt_counts"].get("unplaced", 0) >= 0
    assert res["test_persons"] > 0 and res["dlt"]["persons"] > 0
    for key in ("dlt", "direct", "adapted"):
        assert np.isfinite(res[key]["mpjpe"]) and res[key]["mpjpe"] > 0


def test_an_interrupted_export_leaves_no_partial_copy(tiny_dataset, tmp_path, monkeypatch):  # noqa: F811
    from pipeline.io import licampose_export as ex

    def fail(fr, out):
        raise KeyboardInterrupt

    monkeypatch.setattr(ex, "export_frame", fail)
    with pytest.raises(KeyboardInterrupt):
        ex.export(tiny_dataset, tmp_path / "lc")
    assert list(tmp_path.iterdir()) == []


def test_export_removes_a_killed_exports_folder_and_keeps_a_live_ones(tiny_dataset, tmp_path):  # noqa: F811
    """A `kill -9`ed export leaves `<out>.<pid>.tmp/`: the next export to that folder removes it
    (its process is gone) and leaves a running export's (another pid) alone."""
    import subprocess
    import sys

    from pipeline.io import licampose_export as ex

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    stale, live = tmp_path / f"lc.{dead}.tmp", tmp_path / f"lc.{os.getppid()}.tmp"
    for d in (stale, live):
        (d / "points_ped").mkdir(parents=True)
    ex.export(tiny_dataset, tmp_path / "lc", frames=[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lc", live.name]
    assert (tmp_path / "lc" / "calibration.json").is_file()


def test_temporaries_of_killed_runs_are_removed_by_the_next_write(tmp_path):
    """A process killed mid-write (SIGKILL: no cleanup) leaves `<file>.<pid>.tmp` beside the file
    (a checkpoint, a metrics file) or `.<out>.<pid>.tmp/` beside pipeline.pose2d.fill's copy: the
    next write of the same file removes those of dead processes, keeps a live writer's."""
    import subprocess
    import sys

    from sim.atomic import remove_dead_temporaries, write_json_atomic

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()         # a process id that has exited
    stale, live = tmp_path / f".filled.{dead}.tmp", tmp_path / f".filled.{os.getppid()}.tmp"
    for d in (stale, live, tmp_path / ".other.1.tmp"):
        (d / "shard-00000").mkdir(parents=True)
    remove_dead_temporaries(tmp_path, ".filled")
    assert not stale.exists() and live.exists() and (tmp_path / ".other.1.tmp").exists()
    for name in (f"fused.pt.{dead}.tmp", f"fused.pt.{os.getppid()}.tmp", f"other.pt.{dead}.tmp"):
        (tmp_path / name).write_bytes(b"half a checkpoint")
    write_json_atomic(tmp_path / "fused.pt", {"a": 1})
    assert not (tmp_path / f"fused.pt.{dead}.tmp").exists()
    assert (tmp_path / f"fused.pt.{os.getppid()}.tmp").exists() and (tmp_path / f"other.pt.{dead}.tmp").exists()


def test_another_machines_temporaries_are_kept(tmp_path):
    """On a file system shared by several machines (a cluster's), a pid says nothing about another
    host's process: its `<file>.<pid>@<host>.tmp` is kept, this machine's dead writer's removed."""
    import subprocess
    import sys

    from sim import atomic
    from sim.shards import is_own_temp

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    mine, theirs = f"m.json.{dead}@{atomic._HOST}.tmp", f"m.json.{dead}@node-17.cluster.tmp"
    for name in (mine, theirs):
        (tmp_path / name).write_text("half")
    atomic.write_json_atomic(tmp_path / "m.json", {"a": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", theirs]
    assert atomic.temp_name("m.json") == f"m.json.{os.getpid()}@{atomic._HOST}.tmp"
    assert is_own_temp(f"meta.json.{dead}@{atomic._HOST}.tmp") and is_own_temp(f"meta.json.{dead}.tmp")
