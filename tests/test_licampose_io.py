import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.io.licampose import (camera_from_clip_matrix, clip_matrix_projection, detect_layout,
                                   load_licampose, read_pcd, read_ply_xyz, read_pose_json)
from sim.geometry import Camera

EXAMPLES = Path(__file__).resolve().parents[1].parent / "shared" / "licampose_examples"
needs_examples = pytest.mark.skipif(not EXAMPLES.is_dir(), reason="../shared/licampose_examples absent")


def _mean_kp_to_nearest_point_px(cam, points, det):
    uv, _ = cam.project(points)
    ok = det[:, 2] > 0
    d = np.linalg.norm(det[ok, None, :2] - uv[None], axis=-1).min(1)
    return d.mean()


@needs_examples
def test_basketball_person_points_project_onto_their_2d_pose():
    f = load_licampose(EXAMPLES / "BasketBall_example", frame=0)
    assert f.layout == "basketball" and list(f.person_ids) == [1, 2, 3]
    assert f.points.shape == (38197, 3)
    assert [len(p) for p in f.person_points] == [397, 327, 241]
    assert f.det2d.shape == (3, 4, 15, 3)
    assert np.isfinite(f.det2d[0]).all()               # person 001 has poses in all 4 views
    assert (f.det2d[1:, :, :, 2] == 0).all()           # the others have none: missing, not zeros
    for v, cam in enumerate(f.cameras):
        assert cam.width == 2048 and cam.height == 1536 and not cam.dist.any()
        assert _mean_kp_to_nearest_point_px(cam, f.person_points[0], f.det2d[0, v]) < 6.0
    assert all(p is not None for p in f.image_paths)


@needs_examples
def test_basketball_sync_matrices_project_like_format_md():
    root = EXAMPLES / "BasketBallSync_example"
    f = load_licampose(root, frame=0)
    assert f.layout == "basketball_sync" and list(f.person_ids) == [0, 1, 2, 3]
    assert [len(p) for p in f.person_points] == [285, 246, 102, 210]
    assert f.joints15 is None                      # no joints/ folder in the example
    M = np.loadtxt(root / "images" / "camera_1.txt")
    p = f.person_points[0]
    h = np.c_[p[:, 0], p[:, 2], p[:, 1], np.ones(len(p))] @ M.T
    uv_format = np.c_[2048 * (h[:, 0] / h[:, 3] + 1) / 2, 1536 * (1 - (h[:, 1] / h[:, 3] + 1) / 2)]
    uv, depth = f.cameras[0].project(p)
    assert np.abs(uv - uv_format).max() < 1e-6
    assert np.abs(depth - h[:, 3]).max() < 1e-3
    assert _mean_kp_to_nearest_point_px(f.cameras[0], p, f.det2d[0, 0]) < 6.0
    assert np.isnan(f.det2d[0, 1]).all() or (f.det2d[0, 1, :, 2] == 0).all()


def test_clip_matrix_camera_round_trip():
    cam = Camera.look_at([3.0, -8.0, 1.1], [0.0, 0.0, 1.0], 2048, 1536, 1205.0, cx=1010.0, cy=770.0)
    # build the Unity clip matrix that FORMAT.md's formula inverts: M = B P A^-1 (rows as derived)
    A = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])
    P = np.vstack([cam.projection_matrix(), [0, 0, 0, 1]])  # rows: u*w, v*w, w
    W, H = 2048, 1536
    row3 = P[2]
    M = np.stack([(2 * P[0] / W) - row3, row3 - 2 * P[1] / H, np.zeros(4), row3]) @ np.linalg.inv(A)
    assert np.allclose(clip_matrix_projection(M)[[0, 1, 2]], cam.projection_matrix(), atol=1e-9)
    rec = camera_from_clip_matrix(M)
    X = np.random.default_rng(0).uniform(-2, 2, (50, 3)) + [0, 0, 1]
    assert np.allclose(rec.project(X)[0], cam.project(X)[0], atol=1e-6)
    assert np.allclose(rec.center, cam.center, atol=1e-9)


def test_readers_and_bad_files(tmp_path):
    pts = np.random.default_rng(1).normal(size=(7, 3))
    ply = tmp_path / "p.ply"
    ply.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 7\nproperty double x\n"
                    b"property double y\nproperty double z\nend_header\n" + pts.astype("<f8").tobytes())
    assert np.allclose(read_ply_xyz(ply), pts)
    pcd = tmp_path / "s.pcd"
    pcd.write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\n"
                   "COUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n"
                   "1 2 3 0.5\n4 5 6 0.1\n")
    assert read_pcd(pcd).shape == (2, 4)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([[1, 2, 3]] * 14))
    with pytest.raises(ValueError, match="bad.json"):
        read_pose_json(bad)
    (tmp_path / "x.ply").write_bytes(b"nope")
    with pytest.raises(ValueError, match="x.ply"):
        read_ply_xyz(tmp_path / "x.ply")
    with pytest.raises(ValueError, match="not a LiCamPose"):
        detect_layout(tmp_path)


@needs_examples
def test_basketball_sync_joints_labels_are_reordered_to_z_up(tmp_path):
    import shutil
    root = tmp_path / "sync"
    shutil.copytree(EXAMPLES / "BasketBallSync_example", root)
    f0 = load_licampose(root)
    zup = np.random.default_rng(0).normal(size=(15, 3)) + f0.person_points[0].mean(0)
    (root / "joints" / "0").mkdir(parents=True)
    np.savetxt(root / "joints" / "0" / "joints_0.txt", zup[:, [0, 2, 1]])   # Unity (x, y_up, z)
    f = load_licampose(root)
    neck = (zup[3] + zup[9]) / 2                 # the project's neck: the shoulder midpoint
    assert np.allclose(f.joints15[0], np.r_[neck[None], zup[1:]])
    assert np.isnan(f.joints15[1:]).all()        # other persons unlabelled


def _same_frame(a, b):
    assert list(a.person_ids) == list(b.person_ids)
    assert np.array_equal(a.points, b.points)
    for p, q in zip(a.person_points, b.person_points):
        assert np.array_equal(p, q)
    assert np.array_equal(a.det2d, b.det2d, equal_nan=True)
    assert [p is None for p in a.image_paths] == [p is None for p in b.image_paths]
    assert [p.read_bytes() for p in a.image_paths if p] == [p.read_bytes() for p in b.image_paths if p]


@needs_examples
def test_files_are_read_under_the_names_they_were_found_by(tmp_path):
    """Frames and persons are found by number: a copy whose files are numbered without the
    authors' zero padding (0.pcd, 0_1.ply, 0_1.json; person folder 03, view folder 01) reads the
    same frame. It used to find them, then open padded names that did not exist: persons without
    their clouds or 2D poses and a frame without its scene cloud, with no word said."""
    import re
    import shutil

    root = tmp_path / "bb"
    shutil.copytree(EXAMPLES / "BasketBall_example", root)
    shutil.copytree(EXAMPLES / "datasets" / "calibrations", tmp_path / "datasets" / "calibrations")
    for p in [*root.glob("points_ped/*.ply"), *root.glob("pose_2d_ped/camera_*/*.json"), *root.glob("points_pcd_roi/*.pcd"),
              *root.glob("images/camera/camera_*/*.jpeg")]:
        p.rename(p.with_name(re.sub(r"\d+", lambda m: str(int(m.group())), p.name)))
    assert (root / "points_pcd_roi" / "0.pcd").is_file() and (root / "points_ped" / "0_1.ply").is_file()
    for frame in (0, 1):
        _same_frame(load_licampose(root, frame), load_licampose(EXAMPLES / "BasketBall_example", frame))
    assert load_licampose(root, 0).meta["scene_cloud"] and all(load_licampose(root, 0).image_paths)
    (root / "points_ped" / "000000_001.ply").write_bytes((root / "points_ped" / "0_1.ply").read_bytes())
    with pytest.raises(ValueError, match=r"points_ped/0_1.ply: names the same frame and person as 000000_001.ply"):
        load_licampose(root, 0)

    sync = tmp_path / "sync"
    shutil.copytree(EXAMPLES / "BasketBallSync_example", sync)
    pid = sorted(d.name for d in (sync / "points_ped").iterdir())[-1]
    (sync / "points_ped" / pid).rename(sync / "points_ped" / f"0{pid}")
    for d in sorted((sync / "pred_2d_folder").glob("*/*")):
        d.rename(d.with_name(f"0{d.name}"))
    for p in sync.glob("points_ped/*/*.ply"):
        p.rename(p.with_name(f"{int(p.stem)}.ply"))
    for d in [d for d in (sync / "images").iterdir() if d.is_dir()]:
        d.rename(d.with_name(f"00{d.name}"))
    _same_frame(load_licampose(sync, 0), load_licampose(EXAMPLES / "BasketBallSync_example", 0))


@needs_examples
def test_a_folder_loads_every_frame_as_load_licampose_does():
    from pipeline.io.licampose import LiCamPoseFolder, licampose_frames

    for name in ("BasketBall_example", "BasketBallSync_example"):
        root = EXAMPLES / name
        folder = LiCamPoseFolder(root)
        assert folder.frames == licampose_frames(root) and len(folder.frames) > 1
        for f in folder.frames:
            a, b = folder.load(f), load_licampose(root, f)
            _same_frame(a, b)
            assert a.meta == b.meta and a.image_paths == b.image_paths
        a.cameras[0].K[0, 0] = -1.0                      # a caller changing its frame's camera
        assert folder.load(folder.frames[0]).cameras[0].K[0, 0] > 0


def test_a_sequence_is_listed_once_however_many_frames_are_read(tmp_path, monkeypatch):
    """Reading a sequence frame after frame through one LiCamPoseFolder lists each folder once
    (load_licampose per frame lists them all again: seconds a frame on a long, crowded capture,
    `python -m pipeline.io.licampose_bench`)."""
    import os

    from pipeline.io import licampose
    from pipeline.io.licampose_bench import write_sequence

    listings = []
    scandir = os.scandir
    monkeypatch.setattr(licampose.os, "scandir", lambda path: listings.append(str(path)) or scandir(path))
    counts = {}
    for frames in (2, 6):
        root = tmp_path / f"seq{frames}"
        write_sequence(root, frames, persons=2, views=2)
        listings.clear()
        folder = licampose.LiCamPoseFolder(root)
        loaded = [folder.load(f) for f in folder.frames]
        assert [fr.index for fr in loaded] == list(range(frames))
        assert all(len(fr.person_ids) == 2 and fr.det2d.shape == (2, 2, 15, 3) for fr in loaded)
        assert len(listings) == len(set(listings))         # no folder listed twice
        counts[frames] = len(listings)
        listings.clear()
        load_licampose(root, 0)
        per_call = len(listings)
    assert counts[2] == counts[6] == per_call


def test_the_listing_benchmark_prints_both_ways(capsys):
    from pipeline.io.licampose_bench import main

    main(["--frames", "3", "--persons", "1", "--views", "1", "--sample", "2"])
    out = capsys.readouterr().out
    for key in ("licampose_bench_listing_s", "licampose_bench_folder_ms_per_frame",
                "licampose_bench_per_call_ms_per_frame"):
        assert f"{key}: " in out


@needs_examples
def test_sync_frames_list_their_own_persons_and_stray_matrices_are_no_cameras(tmp_path):
    """A BasketBallSync person folder lists a person, not every frame's: a frame holds the persons
    with a file for it. images/camera_1_old.txt is not a view (it became a fifth camera, paired
    with the wrong 2D poses); two files numbering one view are one line naming both; --calibration
    on a Sync folder, a missing calibration and an empty uncalibrated view folder are handled."""
    import shutil

    from pipeline.io.licampose import LiCamPoseFolder

    sync = tmp_path / "sync"
    shutil.copytree(EXAMPLES / "BasketBallSync_example", sync)
    folder = LiCamPoseFolder(sync)
    for t in folder.frames:
        fr = folder.load(t)
        for k, pid in enumerate(fr.person_ids):
            has = (len(fr.person_points[k]) or (fr.det2d[k, ..., 2] > 0).any()
                   or (fr.joints15 is not None and np.isfinite(fr.joints15[k]).any()))
            assert has, f"frame {t} lists person {pid} without any file for it"
    n_cams = len(folder.load(0).cameras)
    shutil.copy(sync / "images" / "camera_2.txt", sync / "images" / "camera_1_old.txt")
    assert len(load_licampose(sync, 0).cameras) == n_cams
    shutil.copy(sync / "images" / "camera_2.txt", sync / "images" / "camera_01.txt")
    with pytest.raises(ValueError, match=r"camera_1.txt: names the same number as camera_01.txt|camera_01.txt: names the same number as camera_1.txt"):
        load_licampose(sync, 0)
    with pytest.raises(ValueError, match="is for the BasketBall layout"):
        LiCamPoseFolder(EXAMPLES / "BasketBallSync_example", calibration=tmp_path / "c.json")

    bb = tmp_path / "bb"
    shutil.copytree(EXAMPLES / "BasketBall_example", bb)
    shutil.copytree(EXAMPLES / "datasets" / "calibrations", tmp_path / "datasets" / "calibrations")
    (bb / "pose_2d_ped" / "camera_7").mkdir()          # an empty folder is no view's poses
    assert len(load_licampose(bb, 0).cameras) == 4
    with pytest.raises(ValueError, match=r"nope.json: calibration file not found"):
        load_licampose(bb, 0, calibration=tmp_path / "nope.json")
    with pytest.raises(ValueError, match=r"is a folder, expected a calibration.json file"):
        load_licampose(bb, 0, calibration=tmp_path)
