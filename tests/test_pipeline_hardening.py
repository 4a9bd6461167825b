"""Issue 13, pipeline side: robust --auto-range, the simulated-data overlay, no temporary litter,
no person silently dropped by the LiCamPose path, DVC analytics off, and no network socket opened
by a small generation + detection + pose run."""
from __future__ import annotations

import configparser
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import yaml

from pipeline.detect.__main__ import main as detect_main
from pipeline.detect.synthetic import synthetic_frame
from pipeline.pose.infer import PersonPose, main as infer_main, render_overlay
from sim.dataset import SimDataset
from tests.simdata import TINY, tiny_dataset  # noqa: F401  (session fixture)
from tests.test_pipeline_bad_inputs import DETECT_SMALL, PLY_HEAD, basketball, detector_ckpt, pose_ckpt, write

ROOT = Path(__file__).resolve().parents[1]


def write_ply(path: Path, points: np.ndarray):
    header = PLY_HEAD.replace("ascii", "binary_little_endian").format(n=len(points))
    path.write_bytes(header.encode() + np.asarray(points, "<f4").tobytes())


def test_auto_range_ignores_a_stray_point_and_says_so(tmp_path, capsys):
    frame = synthetic_frame(7, 0, num_people=3, court=(8, 6), num_points=8000)
    write_ply(tmp_path / "scene.ply", np.vstack([frame.points, [[1e6, 0.0, 1.0]]]))
    assert detect_main([str(tmp_path / "scene.ply"), "--auto-range"]) == 0
    out, err = capsys.readouterr()
    assert "3 people" in out
    assert "auto-range" in err and f"1 of {len(frame.points) + 1} points outside, ignored" in err
    # the range covers the people: the same boxes as with the stray point removed
    write_ply(tmp_path / "clean.ply", frame.points)
    assert detect_main([str(tmp_path / "clean.ply"), "--auto-range"]) == 0
    assert capsys.readouterr().out.splitlines()[2:] == out.splitlines()[2:]


def test_overlay_of_simulated_data_shows_the_people(tiny_dataset, tmp_path):  # noqa: F811
    """Stored images are at render.scale of the calibrated resolution: the crop around the
    projected people must land on them (it used to fall outside the small image: black tiles)."""
    from PIL import Image

    ds = SimDataset(tiny_dataset)
    fr = ds.frame(0, labels=True)
    images = fr.images()
    assert images[0].shape[1] < fr.cameras[0].width           # really a scaled-down image
    poses = [PersonPose(int(i), j, np.zeros(15), j.mean(0), 0) for i, j in zip(fr.person_ids, fr.joints15)]
    out = render_overlay(images, fr.cameras, poses, tmp_path / "o.png", det2d=fr.det2d, width=256)
    canvas = np.asarray(Image.open(out).convert("RGB")).astype(float)
    # the crops hold the images' pixels around the people (floor, bodies), not the black fill
    # outside a too-small image (the bug: 0.0 of the canvas was non-black)
    assert (canvas.sum(-1) > 0).mean() > 0.2
    first_tile = canvas[: canvas.shape[0] // 3, :128]
    assert (first_tile.sum(-1) > 0).mean() > 0.2


def test_sim_inference_leaves_no_temporary_files(tiny_dataset, tmp_path, monkeypatch, capsys):  # noqa: F811
    import tempfile

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.setenv("TMPDIR", str(scratch))
    ck = pose_ckpt(tmp_path)
    infer_main(["--checkpoint", ck, "--sim", str(tiny_dataset), "--out", str(tmp_path / "p.json"),
                "--render", str(tmp_path / "o.png")])
    assert list(scratch.iterdir()) == []
    assert (tmp_path / "o.png").is_file() and json.loads((tmp_path / "p.json").read_text())["persons"]


def test_licampose_person_seen_nowhere_is_listed_not_dropped(tmp_path, capsys):
    root = Path(basketball(tmp_path))
    write(root / "points_ped" / "000000_002.ply", PLY_HEAD.format(n=0))    # person 2: an empty cloud
    ck = pose_ckpt(tmp_path)
    infer_main(["--checkpoint", ck, "--licampose", str(root), "--out", str(tmp_path / "p.json"),
                "--pose2d", "provided"])
    doc = json.loads((tmp_path / "p.json").read_text())
    assert [p["person_id"] for p in doc["persons"]] == [1, 2]
    assert "cannot place" in doc["persons"][1]["note"] and doc["persons_not_placed"] == [2]
    assert "1 of 2 persons could not be estimated (cannot place: no points" in capsys.readouterr().err


def test_licampose_calibration_keys_name_the_pose_folders(tmp_path):
    """Cameras numbered 1..3 in calibration.json read pose_2d_ped/camera_1..3 (not camera_0..2)."""
    from pipeline.io.licampose import load_licampose
    from tests.test_pipeline_bad_inputs import calibration

    cal = {str(int(k) + 1): v for k, v in calibration(3).items()}
    root = Path(basketball(tmp_path, pose_views=(1, 2, 3), calib=cal))
    fr = load_licampose(root)
    assert [c.name for c in fr.cameras] == ["camera_1", "camera_2", "camera_3"]
    assert (fr.det2d[0, :, :, 2] > 0).all()


def test_dvc_analytics_and_update_check_are_off_in_the_repository_config():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / ".dvc" / "config")
    assert cfg.get("core", "analytics") == "false" and cfg.get("core", "check_update") == "false"
    assert cfg.get("hydra", "enabled") == "true"
    env = {k: v for k, v in os.environ.items() if k not in ("DVC_NO_ANALYTICS", "DVC_TEST", "CI")}
    code = "from dvc.analytics import is_enabled; from dvc.updater import Updater; print(is_enabled())"
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert run.stdout.strip() == "False", run.stderr


NETGUARD = textwrap.dedent('''
    """Test guard: any attempt of this process to use an internet socket is logged and refused."""
    import os
    import socket

    _LOG = os.environ.get("NETGUARD_LOG")
    _INET = (socket.AF_INET, socket.AF_INET6)


    def _refuse(what):
        if _LOG:
            with open(_LOG, "a") as fh:
                fh.write(f"{os.getpid()} {what}\\n")
        raise OSError(101, f"network use blocked by the test: {what}")


    def _wrap(name):
        original = getattr(socket.socket, name)

        def method(self, *args, **kwargs):
            if self.family in _INET:
                _refuse(f"{name} {args[:1]!r}")
            return original(self, *args, **kwargs)
        setattr(socket.socket, name, method)


    for _name in ("connect", "connect_ex", "sendto", "bind"):
        _wrap(_name)


    def _resolve(name):
        def resolver(*args, **kwargs):
            _refuse(f"{name} {args[:1]!r}")
        setattr(socket, name, resolver)


    for _name in ("getaddrinfo", "gethostbyname", "gethostbyname_ex", "create_connection"):
        _resolve(_name)
''')


def test_generation_detection_and_pose_open_no_network_socket(tmp_path):
    """A small simulation, detection (CLI and stage) and pose inference (CLI and stage) run with a
    sitecustomize that logs and refuses every AF_INET/AF_INET6 connect, send, bind and name lookup
    (AF_UNIX sockets of multiprocessing/loky stay allowed); every command succeeds, nothing is logged."""
    guard = tmp_path / "guard"
    guard.mkdir()
    (guard / "sitecustomize.py").write_text(NETGUARD)
    log = tmp_path / "net.log"
    env = {**os.environ, "PYTHONPATH": f"{guard}{os.pathsep}{ROOT}", "NETGUARD_LOG": str(log),
           "PYOPENGL_PLATFORM": "egl"}
    for key in ("DVC_NO_ANALYTICS", "DVC_TEST", "CI"):
        env.pop(key, None)

    def run(*argv, cwd=tmp_path):
        done = subprocess.run([sys.executable, *argv], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (argv, done.stderr[-3000:])
        return done

    # the guard is active in the children
    probe = subprocess.run([sys.executable, "-c", "import socket; socket.create_connection(('example.org', 80))"],
                           env=env, capture_output=True, text=True, timeout=60)
    assert probe.returncode != 0 and "blocked by the test" in probe.stderr
    log.unlink()
    ds = tmp_path / "ds"
    run("-m", "sim", *TINY, f"out={ds}")
    points = SimDataset(ds).frame(0).points
    write_ply(tmp_path / "scene.ply", points)
    run("-m", "pipeline.detect", str(tmp_path / "scene.ply"), "--auto-range", "--json", str(tmp_path / "boxes.json"))
    det = detector_ckpt(tmp_path)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({
        "detect": DETECT_SMALL,
        "pose": {"model": "fast", "width": 4, "variants": ["fused"], "cube": {"grid": 8}, "out_dir": str(tmp_path / "pose"),
                 "test_data": str(ds), "max_test_persons": 2, "metrics": str(tmp_path / "pose.json"),
                 "per_joint_csv": str(tmp_path / "pose.csv")}}))
    run("-m", "pipeline.detect.stage", "eval", "--params", "params.yaml", "--test", str(ds), "--checkpoint", det,
        "--metrics", "detect.json", "--pr", "pr.csv")
    pose_ckpt(tmp_path / "pose")
    run("-m", "pipeline.pose.infer", "--checkpoint", str(tmp_path / "pose" / "fused.pt"), "--sim", str(ds),
        "--out", "poses.json", "--render", "overlay.png")
    run("-m", "pipeline.pose.stage", "evaluate", "--params", "params.yaml")
    # dvc's analytics and updater daemons reset PYTHONPATH (the guard cannot see them): dvc must not
    # start them at all with the repository's .dvc/config (with analytics on it spawns both)
    doctor = run("-m", "dvc", "doctor", "-v", cwd=ROOT)
    assert "Analytics is disabled" in doctor.stdout + doctor.stderr
    assert "Trying to spawn" not in doctor.stdout + doctor.stderr
    for name in ("boxes.json", "detect.json", "poses.json", "overlay.png", "pose.json"):
        assert (tmp_path / name).is_file(), name
    assert not log.exists(), log.read_text()


def test_licampose_render_without_view_images_says_so(tmp_path, capsys):
    root = basketball(tmp_path)                      # calibration, clouds and 2D poses, no images/
    infer_main(["--checkpoint", pose_ckpt(tmp_path), "--licampose", root, "--out", str(tmp_path / "p.json"),
                "--render", str(tmp_path / "o.png")])
    err = capsys.readouterr().err
    assert "no image for view(s) camera_0, camera_1, camera_2: drawn on grey" in err
    assert (tmp_path / "o.png").is_file()
