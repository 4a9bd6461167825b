"""Rigs from calibration files (LiCamPose calibration.json, BasketBallSync clip matrices, OpenCV
FileStorage YAML/JSON) and back (export to OpenCV): projections reproduced, round trips exact,
bad files refused with one line naming the file and key."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from sim.rigs.calibration import (CalibrationError, clip_matrix_projection, export_opencv,
                                  import_rig, read_licampose, read_licampose_sync, read_opencv)
from tests.labelcheck import assert_labels_consistent

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(__file__).resolve().parents[2] / "shared" / "licampose_examples"
BASKETBALL = SHARED / "datasets" / "calibrations" / "BasketBall" / "calibration.json"
SYNC_IMAGES = SHARED / "BasketBallSync_example" / "images"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/licampose_examples absent")


def sim_config(rig: dict, *overrides):
    from omegaconf import OmegaConf

    from sim.config import load_config
    from tests.simdata import compose_raw

    data = OmegaConf.to_container(compose_raw(*overrides), resolve=True)
    data["rig"] = rig
    return load_config(data)


def opencv_project(X, c):
    """The calibration's own projection (OpenCV model), written out independently of sim.geometry."""
    Xc = X @ np.asarray(c["R"]).T + np.asarray(c["T"]).reshape(3)
    x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
    (k1,), (k2,), (k3,) = c["k"]
    (p1,), (p2,) = c["p"]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([c["fx"] * xd + c["cx"], c["fy"] * yd + c["cy"]], 1), Xc[:, 2]


@needs_shared
def test_imported_basketball_calibration_reproduces_its_projection(tmp_path):
    from sim.dataset import SimDataset
    from sim.generate import generate_dataset

    rig, header = import_rig(BASKETBALL, "licampose", name="bb", floor_z=-1.235, lidar="mid100",
                             num_people=2)
    assert "shifted by +1.235 m" in header and "lidar_offset" in header
    cfg = sim_config(rig, "frames=1", "render=none", "output.progress=false",
                     "rig.num_people=2")
    out = generate_dataset(cfg, out=tmp_path / "bb")
    ds = SimDataset(out)
    calib = json.loads(BASKETBALL.read_text())
    rng = np.random.default_rng(0)
    xmin, xmax, ymin, ymax = rig["bounds"]
    X_file = np.c_[rng.uniform(xmin, xmax, 500), rng.uniform(ymin, ymax, 500),
                   rng.uniform(-1.235, 0.8, 500)]                      # the court, file frame
    frame = ds.frame(0)
    assert len(frame.cameras) == 4
    for v, cam in enumerate(frame.cameras):
        ref, depth = opencv_project(X_file, calib[str(v)])
        uv, d = cam.project(X_file + [0.0, 0.0, 1.235])                  # simulator frame: floor z = 0
        front = depth > 0.5
        np.testing.assert_allclose(uv[front], ref[front], atol=1e-6)
        np.testing.assert_allclose(d[front], depth[front], atol=1e-9)
        assert (cam.width, cam.height) == (2048, 1536)
    assert [l.model["model"] for l in ds.rig.lidars] == ["mid100"] * 4
    assert_labels_consistent(out, cfg)


def test_export_import_round_trip_is_exact(tmp_path):
    from sim.rigs import build_cameras, build_lidars

    from sim.config import load_config
    from tests.simdata import compose_raw

    cfg = load_config(compose_raw("rig=heterogeneous"))
    path = tmp_path / "het.yaml"
    r = subprocess.run([sys.executable, "-m", "sim.rigs", "export", "heterogeneous", "--format", "opencv",
                        "--out", str(path)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert path.read_text().startswith("%YAML:1.0")
    cams0 = build_cameras(cfg.rig)
    lid0 = {l.name: l.pose for l in build_lidars(cfg.rig, cfg.lidar)}
    rig, header = import_rig(path, "opencv", name="again")
    assert "LiDAR poses from the file" in header
    again = sim_config(rig)
    cams1 = build_cameras(again.rig)
    lid1 = {l.name: l.pose for l in build_lidars(again.rig, again.lidar)}
    assert [c.name for c in cams1] == [c.name for c in cams0]
    for a, b in zip(cams0, cams1):
        assert (a.width, a.height) == (b.width, b.height)
        for key in ("K", "R", "t", "dist"):
            np.testing.assert_allclose(getattr(b, key), getattr(a, key), atol=1e-9)
    for name in lid0:
        np.testing.assert_allclose(lid1[name], lid0[name], atol=1e-9)


def test_round_trip_keeps_camera_only_and_lidar_only_nodes(tmp_path):
    """The mixed preset (two camera-only nodes, one LiDAR-only): export writes `lidar: "none"` on
    the camera-only cameras and the LiDAR-only node as an entry with its lidar_pose alone, so the
    imported rig has the same cameras and the same LiDARs, node for node (before, the LiDAR-only
    node was dropped and the camera-only nodes came back with a LiDAR each)."""
    from sim.config import load_config
    from sim.rigs import build_cameras, build_lidars
    from tests.simdata import compose_raw

    cfg = load_config(compose_raw("rig=mixed"))
    cams0 = build_cameras(cfg.rig)
    lid0 = {l.name: l.pose for l in build_lidars(cfg.rig, cfg.lidar)}
    assert len(cams0) == 4 and sorted(lid0) == ["n0", "n1", "n4"]
    path = tmp_path / "mixed.yaml"
    path.write_text(export_opencv(cams0, lid0))
    rig, header = import_rig(path, "opencv", name="again", bounds=cfg.rig.bounds)
    assert "4 cameras, 1 LiDAR-only node)" in header
    again = sim_config(rig)
    cams1 = build_cameras(again.rig)
    lid1 = {l.name: l.pose for l in build_lidars(again.rig, again.lidar)}
    assert [c.name for c in cams1] == [c.name for c in cams0] and sorted(lid1) == sorted(lid0)
    for a, b in zip(cams0, cams1):
        for key in ("K", "R", "t", "dist"):
            np.testing.assert_allclose(getattr(b, key), getattr(a, key), atol=1e-9)
    for name in lid0:
        np.testing.assert_allclose(lid1[name], lid0[name], atol=1e-9)
    # a camera-only entry that also has a lidar_pose contradicts itself: one line naming it
    from sim.rigs.calibration import _cv_matrix

    pose = f"   lidar_pose: {_cv_matrix(np.eye(4))}".replace("\n", "\n   ")
    bad = path.read_text().replace('   lidar: "none"', '   lidar: "none"\n' + pose, 1)
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(CalibrationError, match=r"bad\.yaml: n2\.lidar: none, but the camera has a lidar_pose"):
        import_rig(tmp_path / "bad.yaml", "opencv", bounds=cfg.rig.bounds)


def clip_matrix_of(cam):
    """The Unity clip matrix whose FORMAT.md projection is `cam` (the inverse of the reader)."""
    from sim.rigs.calibration import UNITY_TO_ZUP

    P = cam.K @ np.hstack([cam.R, cam.t[:, None]]) @ UNITY_TO_ZUP   # acting on Unity (x, y_up, z)
    M3 = P[2]
    M0 = 2 * P[0] / cam.width - M3
    M1 = M3 - 2 * P[1] / cam.height
    return np.stack([M0, M1, [0.0, 0.0, 1.0, -0.3], M3])


def test_clip_matrices_import_exactly(tmp_path):
    from sim.geometry import Camera

    truth = [Camera.look_at([10 * np.cos(a), 8 * np.sin(a), 1.1], [0, 0, 0.9], 2048, 1536,
                            fx=1205.0 + i, fy=1206.0, cx=1010.0 + 3 * i, cy=770.0, name=f"camera_{i + 1}")
             for i, a in enumerate(np.linspace(0, 2 * np.pi, 4, endpoint=False))]
    for cam in truth:
        np.savetxt(tmp_path / f"{cam.name}.txt", clip_matrix_of(cam), delimiter="\t")
    cams = read_licampose_sync(tmp_path)
    assert [c.name for c in cams] == [c.name for c in truth]
    for c, t in zip(cams, truth):
        np.testing.assert_allclose(c.K, t.K, atol=1e-6)
        np.testing.assert_allclose(c.R, t.R, atol=1e-9)
        np.testing.assert_allclose(c.t, t.t, atol=1e-8)
    rig, _ = import_rig(tmp_path, "licampose_sync", name="sync", lidar="mid40")
    assert all(n["lidar"] == "mid40" and n["lidar_offset"] == [0.0, 0.0, 0.15] for n in rig["nodes"])


@needs_shared
def test_basketball_sync_clip_matrices_reproduce_the_format_projection():
    cams = read_licampose_sync(SYNC_IMAGES)
    assert len(cams) == 4
    rng = np.random.default_rng(1)
    X = np.c_[rng.uniform(0, 30, 300), rng.uniform(-15, 0, 300), rng.uniform(0, 2, 300)]
    for c, f in zip(cams, sorted(SYNC_IMAGES.glob("camera_*.txt"))):
        M = np.loadtxt(f)
        h = M @ np.c_[X[:, 0], X[:, 2], X[:, 1], np.ones(len(X))].T      # FORMAT.md, literally
        u = 2048 * (h[0] / h[3] + 1) / 2
        v = 1536 * (1 - (h[1] / h[3] + 1) / 2)
        uv, depth = c.camera().project(X)
        front = h[3] > 0.5
        # exact but for the files' rounding skew (< 0.01 px, dropped: the cameras have no skew)
        np.testing.assert_allclose(uv[front], np.c_[u, v][front], atol=0.01)
        np.testing.assert_allclose(depth[front], h[3][front], rtol=1e-4)  # M3 is ~unit to 5 digits
        assert 1190 < c.K[0, 0] < 1220 and abs(c.camera().center[2] - 1.10) < 0.05


def test_opencv_json_with_rvec_and_single_camera(tmp_path):
    from sim.geometry import look_at_rotation

    R = look_at_rotation([4, 0, 2], [0, 0, 1])
    theta = np.arccos((np.trace(R) - 1) / 2)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * np.sin(theta))
    mat = lambda a: {"type_id": "opencv-matrix", "rows": np.atleast_2d(a).shape[0],  # noqa: E731
                     "cols": np.atleast_2d(a).shape[1], "dt": "d", "data": np.ravel(a).tolist()}
    data = {"image_width": 1280, "image_height": 720,
            "camera_matrix": mat([[900, 0, 640], [0, 900, 360], [0, 0, 1]]),
            "distortion_coefficients": mat([[-0.1, 0.01, 0, 0]]), "rvec": mat(w * theta),
            "tvec": mat(-R @ [4, 0, 2])}
    (tmp_path / "cam.json").write_text(json.dumps(data))
    (cam,) = read_opencv(tmp_path / "cam.json")
    np.testing.assert_allclose(cam.R, R, atol=1e-12)
    np.testing.assert_allclose(cam.camera().center, [4, 0, 2], atol=1e-12)
    assert (cam.width, cam.height) == (1280, 720) and cam.dist.tolist() == [-0.1, 0.01, 0, 0, 0]


def _licampose_file(tmp_path, edit):
    src = json.loads(BASKETBALL.read_text()) if BASKETBALL.is_file() else {
        "0": {"k": [[0.0], [0.0], [0.0]], "p": [[0.0], [0.0]], "R": np.eye(3)[[0, 2, 1]].tolist(),
              "T": [[0.0], [1.0], [10.0]], "fx": 1000.0, "fy": 1000.0, "cx": 1000.0, "cy": 700.0}}
    edit(src)
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(src).replace('"nan"', "NaN"))
    return path


@pytest.mark.parametrize("edit, key", [
    (lambda c: c["0"].pop("fx"), "0.fx: missing"),
    (lambda c: c["0"].__setitem__("cy", "nan"), "0.cy: holds NaN"),
    (lambda c: c["0"].__setitem__("R", [[1, 0, 0], [0, 1, 0], [0, 0.3, 1]]), "0.R: not a rotation matrix"),
    (lambda c: c["0"].__setitem__("T", [[1.0], [2.0]]), "0.T: expected 3 numbers"),
    (lambda c: c.__setitem__("front", {}), "key 'front' is not a camera number"),
    # JSON's true and numbers as strings are not numbers (true used to become a 1 px focal length)
    (lambda c: c["0"].__setitem__("fx", True), "0.fx: expected numbers, got 'True'"),
    (lambda c: c["0"].__setitem__("fy", "1200"), "0.fy: expected numbers, got '1200'"),
    (lambda c: c["0"]["T"].__setitem__(1, [False]), "0.T: expected numbers"),
])
def test_bad_licampose_calibration_names_file_and_key(tmp_path, edit, key):
    path = _licampose_file(tmp_path, edit)
    with pytest.raises(CalibrationError) as e:
        import_rig(path, "licampose", floor_z=-1.235)
    msg = str(e.value)
    assert str(path) in msg and key in msg and "\n" not in msg, msg


def test_bad_opencv_and_cli_errors_are_one_line_and_write_nothing(tmp_path):
    bad = tmp_path / "cams.yaml"
    bad.write_text("%YAML:1.0\n---\ncam0:\n   camera_matrix: !!opencv-matrix\n      rows: 3\n      cols: 3\n"
                   "      dt: d\n      data: [900, 0, 640, 0, 900, 360, 0, 0, 1]\n"
                   "   R: !!opencv-matrix\n      rows: 3\n      cols: 3\n      dt: d\n"
                   "      data: [2, 0, 0, 0, 1, 0, 0, 0, 1]\n   T: [0, 0, 5]\n")
    with pytest.raises(CalibrationError, match=r"cams\.yaml: cam0\.R: not a rotation matrix"):
        read_opencv(bad)
    out = tmp_path / "rig" / "x.yaml"
    for args, key in ((["import", str(bad), "--format", "opencv"], "cam0.R: not a rotation"),
                      (["import", str(tmp_path / "none.json"), "--format", "licampose"],
                       f"{tmp_path / 'none.json'}: calibration file not found"),
                      (["import", str(bad), "--format", "opencv", "--lidar", "hdl64"], "--lidar: unknown model")):
        r = subprocess.run([sys.executable, "-m", "sim.rigs", *args, "--out", str(out)],
                           capture_output=True, text=True, cwd=ROOT, timeout=120)
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        assert r.returncode == 2 and len(lines) == 1 and key in lines[0] and "not JSON" not in lines[0], r.stderr
        assert not out.exists()


def test_calibration_whose_cameras_miss_the_area_is_refused(tmp_path):
    from sim.geometry import Camera

    cam = Camera.look_at([0, 0, 2], [10, 0, 2], 640, 480, fx=500)
    text = export_opencv([cam])
    (tmp_path / "c.yaml").write_text(text)
    with pytest.raises(CalibrationError, match=r"c\.yaml: rig\.nodes\[0\]\.extrinsics: camera .* does not see"):
        import_rig(tmp_path / "c.yaml", "opencv", bounds=[-20, -15, -2, 2])
    assert yaml.safe_load(text.replace("%YAML:1.0\n", "").replace("!!opencv-matrix", ""))


def test_one_licampose_reader_serves_the_rig_importer_and_the_pipeline_importer(tmp_path):
    """read_licampose snaps a rounded R to the nearest rotation for rigs; the pipeline's importer
    reads the same file through it keeping the file's R bit for bit, and cameras without k / p."""
    from pipeline.io.licampose import cameras_from_calibration
    from sim.rigs.calibration import read_licampose

    R = np.eye(3)[[0, 2, 1]] * [[1], [1], [-1]]          # a proper rotation, then rounded by 4e-4
    R_file = np.round(R + [[4e-4, 0, 0], [0, 0, 0], [0, 0, 0]], 6)
    cal = {"0": {"R": R_file.tolist(), "T": [0.0, 1.0, 10.0], "fx": 1000.0, "fy": 1000.0, "cx": 1000.0,
                 "cy": 700.0, "k": [0.1, 0.0, 0.0], "p": [0.0, 0.0]}}
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(cal))
    rig_R = read_licampose(path)[0].R
    assert np.abs(rig_R @ rig_R.T - np.eye(3)).max() < 1e-12 and not np.array_equal(rig_R, R_file)
    cam = cameras_from_calibration(path)[0]
    assert np.array_equal(cam.R, R_file) and not cam.dist.any()
    assert cameras_from_calibration(path, apply_distortion=True)[0].dist.tolist() == [0.1, 0, 0, 0, 0]
    del cal["0"]["k"], cal["0"]["p"]
    path.write_text(json.dumps(cal))
    assert not cameras_from_calibration(path, apply_distortion=True)[0].dist.any()
    with pytest.raises(CalibrationError, match=r"0\.k: missing"):
        read_licampose(path)
    # a camera's own width / height (the exporter writes them) override the default size, for the
    # rig importer and the pipeline's importer alike; a bad one names its key
    cal["0"].update(k=[0.0, 0.0, 0.0], p=[0.0, 0.0], width=1280, height=720.0)
    path.write_text(json.dumps(cal))
    assert [(c.width, c.height) for c in read_licampose(path)] == [(1280, 720)]
    assert (cameras_from_calibration(path)[0].width, cameras_from_calibration(path)[0].height) == (1280, 720)
    for bad in (0, 720.5, True, "720", float("inf")):
        cal["0"]["height"] = bad
        path.write_text(json.dumps(cal).replace("Infinity", "1e999"))
        with pytest.raises(CalibrationError, match=r"calibration.json: 0\.height: must be a whole number of pixels"):
            read_licampose(path)


def test_import_says_where_a_strong_lens_model_folds_back(tmp_path, capsys):
    """A calibration is fitted on its image, so a strong lens model can fold back just beyond it
    (the real BasketBall lens at 63 deg off-axis, its image reaching 47) or even inside it: import
    says so for each such camera, with the angle, and nothing for a pinhole or a gentle lens."""
    import dataclasses

    from sim.geometry import Camera, lens_fold_radius
    from sim.rigs.__main__ import main

    def cam(name, x, dist):
        c = Camera.look_at([x, -8.0, 2.5], [0.0, 0.0, 1.0], 640, 480, fx=500.0, name=name)
        return dataclasses.replace(c, dist=np.asarray(dist, np.float64))

    cams = [cam("inside", -3.0, [-0.4, 0.0, 0.0, 0.0, 0.0]),          # folds at 42 deg, image reaches 39+
            cam("beyond", 0.0, [-0.1, 0.094, 0.0, 0.0, -0.017]),      # the BasketBall lens: 63 deg
            cam("gentle", 3.0, [-0.05, 0.01, 0.0, 0.0, 0.0]),         # never folds within 84 deg
            cam("pinhole", 5.0, [0.0] * 5)]
    assert abs(np.degrees(np.arctan(lens_fold_radius(cams[1].dist))) - 63) < 0.5
    assert lens_fold_radius(cams[2].dist) == np.inf
    (tmp_path / "c.yaml").write_text(export_opencv(cams))
    main(["import", str(tmp_path / "c.yaml"), "--format", "opencv", "--bounds", "-4", "4", "-3", "3",
          "--out", str(tmp_path / "rig" / "lens.yaml")])
    warnings = [l for l in capsys.readouterr().err.splitlines() if l.startswith("import: warning:")]
    assert len(warnings) == 2 and (tmp_path / "rig" / "lens.yaml").is_file()
    assert "camera inside:" in warnings[0] and "42 deg off-axis, inside the image" in warnings[0]
    assert "camera beyond:" in warnings[1] and "63 deg off-axis (the image reaches" in warnings[1]


def test_a_duplicated_camera_entry_is_warned(tmp_path):
    import copy

    path = _licampose_file(tmp_path, lambda c: c.__setitem__("7", copy.deepcopy(c["0"])))
    with pytest.warns(RuntimeWarning, match=r"camera_7 has the same calibration as camera_0"):
        cams = read_licampose(path)
    assert len(cams) == len(json.loads(path.read_text()))    # kept (it is the file's), and said
