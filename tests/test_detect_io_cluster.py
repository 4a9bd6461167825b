"""Point cloud readers, bad input, ground estimation and the clustering baseline."""
import json
import warnings

import numpy as np
import pytest

from pipeline.detect import ClusterDetector, DetectorConfig, detect_clusters, read_cloud
from pipeline.detect.__main__ import main as cli_main
from pipeline.detect.evaluate import evaluate_detections
from pipeline.detect.ground import estimate_ground, sanitize_points
from pipeline.detect.synthetic import synthetic_frame


def write_pcd_ascii(path, xyzi):
    header = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\n"
              "SIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
              f"WIDTH {len(xyzi)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(xyzi)}\nDATA ascii\n")
    path.write_text(header + "\n".join(" ".join(f"{v:.6f}" for v in row) for row in xyzi) + "\n")


def write_pcd_binary(path, xyz):
    header = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              f"WIDTH {len(xyz)}\nHEIGHT 1\nPOINTS {len(xyz)}\nDATA binary\n")
    path.write_bytes(header.encode() + np.asarray(xyz, "<f4").tobytes())


def write_ply(path, xyz, binary=True):
    header = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\ncomment test\n"
              f"element vertex {len(xyz)}\nproperty double x\nproperty double y\nproperty double z\n"
              "property uchar red\nend_header\n")
    if binary:
        rows = np.zeros(len(xyz), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("r", "u1")])
        rows["x"], rows["y"], rows["z"] = xyz.T
        path.write_bytes(header.encode() + rows.tobytes())
    else:
        path.write_text(header + "\n".join(f"{a} {b} {c} 7" for a, b, c in xyz) + "\n")


def test_readers_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    xyzi = rng.uniform(-5, 5, size=(50, 4)).astype(np.float32)
    write_pcd_ascii(tmp_path / "a.pcd", xyzi)
    pts, inten = read_cloud(tmp_path / "a.pcd")
    np.testing.assert_allclose(pts, xyzi[:, :3], atol=1e-5)
    np.testing.assert_allclose(inten, xyzi[:, 3], atol=1e-5)
    write_pcd_binary(tmp_path / "b.pcd", xyzi[:, :3])
    pts, inten = read_cloud(tmp_path / "b.pcd")
    np.testing.assert_array_equal(pts, xyzi[:, :3])
    assert inten is None
    for binary in (True, False):
        write_ply(tmp_path / "c.ply", xyzi[:, :3].astype(np.float64), binary)
        pts, _ = read_cloud(tmp_path / "c.ply")
        np.testing.assert_allclose(pts, xyzi[:, :3], atol=1e-5)


def test_reader_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        read_cloud(tmp_path / "missing.pcd")
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(ValueError, match="unsupported"):
        read_cloud(tmp_path / "x.xyz")
    (tmp_path / "bad.pcd").write_text("VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n1 2\n")
    with pytest.raises(ValueError, match="bad.pcd.*'z'"):
        read_cloud(tmp_path / "bad.pcd")
    (tmp_path / "trunc.pcd").write_bytes(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 10\nDATA binary\n\x00")
    with pytest.raises(ValueError, match="truncated"):
        read_cloud(tmp_path / "trunc.pcd")


def test_sanitize_drops_nan_with_warning_and_rejects_bad_shapes():
    pts = np.array([[0, 0, 0], [np.nan, 1, 1], [1, np.inf, 0], [2, 2, 2]], dtype=np.float32)
    with pytest.warns(RuntimeWarning, match="dropped 2 of 4"):
        out, inten = sanitize_points(pts, np.ones(4))
    assert out.shape == (2, 3) and inten.shape == (2,)
    with pytest.raises(ValueError, match=r"\(N, 3"):
        sanitize_points(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="intensities"):
        sanitize_points(np.zeros((5, 3)), np.zeros(4))


def test_ground_estimated_when_floor_is_not_at_zero():
    frame = synthetic_frame(3, 0, num_people=4, court=(10, 6), num_points=30000, ground_z=-1.235)
    plane = estimate_ground(frame.points)
    assert plane.z_at(0.0, 0.0) == pytest.approx(-1.235, abs=0.02)
    assert abs(plane.a) < 0.01 and abs(plane.b) < 0.01
    # a cloud without a floor falls back to a low percentile, never an error
    assert np.isfinite(estimate_ground(np.random.default_rng(0).uniform(0, 3, (100, 3))).c)
    assert estimate_ground(np.zeros((0, 3))).c == 0.0


@pytest.mark.parametrize("ground_z", [0.0, -1.235])
def test_cluster_baseline_finds_synthetic_people(ground_z):
    frame = synthetic_frame(5, 0, num_people=6, court=(14, 8), num_points=30000, ground_z=ground_z)
    boxes, scores = detect_clusters(frame.points, frame.point_intensity)
    res = evaluate_detections([(boxes, scores)], [frame.boxes], thresholds=(0.3,))
    # every person is found (BEV IoU >= 0.3), and benches / 3 m poles are rejected by the size filter
    assert res["AP30_bev"].ap > 90
    assert len(boxes) <= len(frame.boxes) + 1
    assert np.all(np.diff(scores) <= 0), "sorted by score"


def test_cluster_bad_input_is_empty_or_clear():
    det = ClusterDetector(DetectorConfig(x_range=(-5, 5), y_range=(-5, 5)))
    assert len(det(np.zeros((0, 3)))) == 0
    far = np.random.default_rng(0).uniform(100, 110, size=(1000, 3))
    assert len(det(far)) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        assert len(det(np.full((10, 3), np.nan))) == 0
    with pytest.raises(ValueError, match="detect.cluster.min_points"):
        from pipeline.detect import ClusterConfig
        ClusterConfig(min_points=0).validate()


def test_cli_prints_and_writes_json(tmp_path, capsys):
    frame = synthetic_frame(7, 0, num_people=3, court=(8, 6), num_points=8000)
    write_pcd_ascii(tmp_path / "scene.pcd", np.c_[frame.points, frame.point_intensity])
    rc = cli_main([str(tmp_path / "scene.pcd"), "--auto-range", "--json", str(tmp_path / "out.json")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "3 people" in out
    data = json.loads((tmp_path / "out.json").read_text())
    assert len(data["boxes"]) == 3 and len(data["scores"]) == 3
    for argv, message in (([str(tmp_path / "nope.ply")], "no such file"),
                          ([str(tmp_path / "scene.pcd"), "--method", "pointpillars"], "checkpoint")):
        with pytest.raises(SystemExit) as exit_info:
            cli_main(argv)
        assert exit_info.value.code == 2 and message in capsys.readouterr().err
