"""pipeline.pose2d: crop geometry, the BlazePose output mapping, masks, the frame logic (with a
stand-in estimator), bad inputs, left/right consistency. The real model runs in
tests/test_pose2d_real.py."""
import json

import numpy as np
import pytest

from pipeline.pose2d.crops import (Crop, PersonMask, box_corners, box_in_view, crop_from_alignment, crop_from_box,
                                   sample_crop)
from pipeline.pose2d.estimator import BLAZEPOSE_TO_15, Pose2D, landmarks_to_15
from pipeline.pose2d.frame import ImageError, Target, estimate_frame, load_image
from pipeline.pose2d.model import ModelFileError, model_path
from sim.errors import UserError
from sim.geometry import Camera
from sim.skeleton import FLIP15, J15


# --- crop geometry ------------------------------------------------------------------------------
def test_crop_maps_round_trip_and_corners():
    c = Crop(center=(100.0, 50.0), size=40.0, rotation=0.4)
    n = np.random.default_rng(0).random((20, 2))
    assert np.allclose(c.from_image(c.to_image(n)), n)
    upright = Crop(center=(100.0, 50.0), size=40.0)
    assert np.allclose(upright.to_image([[0, 0], [1, 1], [0.5, 0.5]]), [[80, 30], [120, 70], [100, 50]])


def test_alignment_crop_is_centred_on_the_hip_and_turns_hip_to_top_upwards():
    up = crop_from_alignment(hip=[200.0, 300.0], top=[200.0, 220.0])
    assert up.center == (200.0, 300.0) and up.size == pytest.approx(2 * 80 * 1.25) and up.rotation == pytest.approx(0)
    # a body lying towards +u: its top must be straight up in the crop
    lying = crop_from_alignment(hip=[200.0, 300.0], top=[280.0, 300.0])
    top_in_crop = lying.from_image([280.0, 300.0])
    assert top_in_crop[0] == pytest.approx(0.5) and top_in_crop[1] < 0.5


def test_crop_from_box_is_square_around_the_box():
    c = crop_from_box([10.0, 20.0], [30.0, 100.0], scale=1.25)
    assert c.center == (20.0, 60.0) and c.size == pytest.approx(100.0)


def test_sample_crop_reads_image_pixels_with_integer_centres():
    H, W = 120, 160
    vv, uu = np.mgrid[0:H, 0:W]
    img = np.stack([uu, vv, np.zeros_like(uu)], -1).astype(np.uint8)   # value = own coordinate
    c = Crop(center=(70.3, 60.7), size=32.0, rotation=0.3)
    x = sample_crop(img, c, 16).astype(np.float64) * 255
    uv = c.pixel_grid(16)
    # bilinear on a ramp is exact up to PIL's 8-bit truncation (< 1 level, never a half-pixel shift)
    assert np.abs(x[..., 0] - uv[..., 0]).max() < 1.0 and np.abs(x[..., 1] - uv[..., 1]).max() < 1.0
    outside = sample_crop(img, Crop(center=(-100.0, -100.0), size=20.0), 8)
    assert (outside == 0).all()


def _camera():
    return Camera.look_at(eye=[0.0, -10.0, 1.5], target=[0.0, 0.0, 1.0], width=640, height=480, fx=500.0)


def test_box_projection_contains_the_projected_body_and_behind_is_none():
    cam = _camera()
    box = np.array([0.0, 0.0, 0.9, 0.5, 0.4, 1.8, 0.3])
    pts = box_corners(box) * 0.9 + box[:3] * 0.1
    lo, hi = box_in_view(cam, box)
    uv, _ = cam.project(pts)
    assert (uv >= lo - 1e-9).all() and (uv <= hi + 1e-9).all()
    assert box_in_view(cam, np.array([0.0, -20.0, 0.9, 0.5, 0.4, 1.8, 0.0])) is None   # behind
    assert box_in_view(cam, np.array([40.0, 0.0, 0.9, 0.5, 0.4, 1.8, 0.0])) is None    # out of the image


def test_person_mask_paints_the_neighbour_only():
    target = np.array([[50.0, y] for y in range(0, 100, 5)])
    other = target + [20.0, 0.0]
    m = PersonMask(target, other, margin=6.0)
    q = np.array([[50.0, 50.0], [54.0, 50.0], [70.0, 50.0], [66.0, 50.0], [150.0, 50.0]])
    assert m.keep(q).tolist() == [True, True, False, False, True]   # target, its margin, neighbour x2, background
    assert not PersonMask(target, np.zeros((0, 2)), margin=6.0).active


# --- output mapping and conventions -------------------------------------------------------------
def test_landmarks_map_to_the_15_joints_with_midpoint_neck_and_hip():
    lm = np.zeros((39, 3))
    lm[:, 0] = np.arange(39)          # u encodes the landmark index
    lm[:, 1] = 2 * np.arange(39)
    lm[:, 2] = 0.9
    lm[12, 2] = 0.3                   # right shoulder less sure: the neck takes the smaller score
    kp = landmarks_to_15(lm)
    for name, idx in BLAZEPOSE_TO_15.items():
        assert kp[J15[name], 0] == idx
    assert kp[J15["neck"], :2].tolist() == [11.5, 23.0] and kp[J15["neck"], 2] == pytest.approx(0.3)
    assert kp[J15["mid_hip"], :2].tolist() == [23.5, 47.0]
    # BlazePose "left" is the person's left, like the project's "l_": no mirror in the mapping
    assert BLAZEPOSE_TO_15["l_shoulder"] == 11 and BLAZEPOSE_TO_15["r_hip"] == 24


# --- the frame logic, with a stand-in estimator ---------------------------------------------------
class ProjectingEstimator:
    """Stand-in: returns the true joints' projection (given in the images' pixels) with flag 1,
    and records the crops it was asked for."""

    name = "stand_in"

    def __init__(self, uv_per_call, flag=1.0):
        self.uv, self.flag, self.crops = list(uv_per_call), flag, []

    def estimate(self, image, crop, keep_fn=None):
        self.crops.append((image.size, crop))
        uv = self.uv.pop(0)
        return Pose2D(keypoints=np.column_stack([uv, np.full(15, 0.8)]), flag=self.flag, crop=crop)


def _person(cam, scale=1.0):
    rng = np.random.default_rng(1)
    joints = np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.3, 0.3, (15, 3)) * [1, 1, 2.5]
    points = joints + rng.normal(0, 0.02, (15, 3))
    uv, _ = (cam.scaled(scale) if scale != 1 else cam).project(joints)
    return joints, points, uv


def test_quarter_scale_images_give_full_resolution_keypoints():
    cam = _camera()
    joints, points, uv_small = _person(cam, 0.25)
    est = ProjectingEstimator([uv_small])
    img = np.zeros((120, 160, 3), dtype=np.uint8)
    res = estimate_frame(est, [img], [cam], [Target(points=points)], left_right=False)
    assert res.status == [["ok"]] and res.notes == [""]
    full, _ = cam.project(joints)
    assert np.abs(res.det2d[0, 0, :, :2] - full).max() < 1e-6
    assert est.crops[0][0] == (160, 120)


def test_low_flag_and_jumps_to_a_neighbour_are_dropped_with_a_status():
    cam = _camera()
    joints, points, uv = _person(cam)
    img = np.zeros((480, 640, 3), dtype=np.uint8)
    low = estimate_frame(ProjectingEstimator([uv], flag=0.1), [img], [cam], [Target(points=points)])
    assert low.status[0][0].startswith("flag 0.10") and np.isnan(low.det2d[0, 0, :, :2]).all()
    assert (low.det2d[0, 0, :, 2] == 0).all()
    jumped = estimate_frame(ProjectingEstimator([uv + [200.0, 0.0]]), [img], [cam], [Target(points=points)])
    assert jumped.status[0][0].startswith("left its box") and (jumped.det2d[0, 0, :, 2] == 0).all()
    assert "no 2D pose in any view" in jumped.notes[0]


def test_a_person_seen_in_no_view_is_kept_with_a_note():
    cam = _camera()
    _, points, uv = _person(cam)
    behind = points + [0.0, -30.0, 0.0]
    img = np.zeros((480, 640, 3), dtype=np.uint8)
    res = estimate_frame(ProjectingEstimator([uv]), [img], [cam], [Target(points=points), Target(points=behind),
                                                                   Target()])
    assert res.det2d.shape == (3, 1, 15, 3)
    assert res.status[1] == ["not in view"] and "not in view" in res.notes[1]
    assert res.status[2] == ["no points and no box"] and res.notes[2]


# --- bad inputs ----------------------------------------------------------------------------------
def test_missing_and_unreadable_images_name_the_file(tmp_path):
    with pytest.raises(ImageError, match="nope.jpeg: image not found"):
        load_image(tmp_path / "nope.jpeg")
    bad = tmp_path / "bad.jpeg"
    bad.write_bytes(b"not a jpeg at all")
    with pytest.raises(ImageError, match="bad.jpeg: unreadable image"):
        load_image(bad)
    from PIL import Image

    Image.new("RGB", (100, 100)).save(tmp_path / "square.png")
    with pytest.raises(ImageError, match="square.png: image is 100x100"):
        load_image(tmp_path / "square.png", _camera())


def test_model_file_missing_or_with_a_wrong_sha256_is_one_line_naming_it(tmp_path, capsys):
    from pipeline.pose2d.fetch import main as fetch_main

    with pytest.raises(ModelFileError, match="pose.tflite: BlazePose model file not found"):
        model_path(tmp_path / "pose.tflite")
    wrong = tmp_path / "pose.tflite"
    wrong.write_bytes(b"\0" * 1000)
    with pytest.raises(ModelFileError, match=r"pose.tflite: sha256 [0-9a-f]{64} differs from the pinned"):
        model_path(wrong)
    with pytest.raises(SystemExit) as e:
        fetch_main(["--check", "--path", str(wrong)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and str(wrong) in err


def _tiny_basketball(tmp_path, image_views=(0, 1), calibrated=(0,)):
    from PIL import Image

    root = tmp_path / "court"
    cam = _camera()
    calib = {str(v): {"R": cam.R.tolist(), "T": cam.t.reshape(3, 1).tolist(), "fx": 500.0, "fy": 500.0,
                      "cx": cam.K[0, 2], "cy": cam.K[1, 2]} for v in calibrated}
    root.mkdir(parents=True)
    (root / "calibration.json").write_text(json.dumps(calib))
    for v in image_views:
        d = root / "images" / "camera" / f"camera_{v}"
        d.mkdir(parents=True)
        Image.new("RGB", (2048, 1536)).save(d / "00000.jpeg")
    (root / "points_ped").mkdir()
    (root / "points_pcd_roi").mkdir()
    pts = np.random.default_rng(0).uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 1.8], (50, 3))
    (root / "points_ped" / "000000_001.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 50\nproperty double x\nproperty double y\nproperty double z\n"
        "end_header\n" + "".join(f"{x} {y} {z}\n" for x, y, z in pts))
    return root


def test_a_view_without_calibration_is_an_error_naming_it(tmp_path):
    from pipeline.io.licampose import load_licampose
    from pipeline.pose2d.licampose import CalibrationError, frame_images

    root = _tiny_basketball(tmp_path)
    fr = load_licampose(root)
    with pytest.raises(CalibrationError, match=r"camera_1: no calibration for view 1"):
        frame_images(root, fr)
    # a view whose image is absent is skipped with a warning naming the file (the others still count)
    ok = _tiny_basketball(tmp_path / "b", image_views=(0,), calibrated=(0, 1))
    with pytest.warns(RuntimeWarning, match=r"camera_1/00000.jpeg: image not found"):
        images = frame_images(ok, load_licampose(ok))
    assert images[0] is not None and images[0].size == (2048, 1536) and images[1] is None
    # the image the loader found is read, whatever its zero padding
    (ok / "images" / "camera" / "camera_0" / "00000.jpeg").rename(ok / "images" / "camera" / "camera_0" / "0.jpeg")
    with pytest.warns(RuntimeWarning, match=r"camera_1/00000.jpeg: image not found"):
        images = frame_images(ok, load_licampose(ok))
    assert images[0] is not None and images[0].size == (2048, 1536)
    # no image in any view: one error naming the frame
    none = _tiny_basketball(tmp_path / "c", image_views=(), calibrated=(0, 1))
    with pytest.raises(ImageError, match=r"frame 0 has no image in any view"):
        frame_images(none, load_licampose(none))
    assert issubclass(CalibrationError, UserError) and issubclass(ImageError, UserError)


# --- left/right consistency -------------------------------------------------------------------------
def test_a_view_with_swapped_legs_is_corrected_by_the_others():
    from pipeline.pose2d.consistency import fix_left_right

    rng = np.random.default_rng(3)
    cams = [Camera.look_at(eye=[8 * np.cos(a), 8 * np.sin(a), 1.5], target=[0, 0, 1.0], width=640, height=480,
                           fx=500.0) for a in np.linspace(0, 2 * np.pi, 4, endpoint=False)]
    joints = np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.4, 0.4, (15, 3)) * [1, 1, 2]
    det = np.stack([np.column_stack([c.project(joints)[0], np.full(15, 0.9)]) for c in cams])
    bad = det.copy()
    legs = [(J15["l_hip"], J15["r_hip"]), (J15["l_knee"], J15["r_knee"]), (J15["l_ankle"], J15["r_ankle"])]
    for a, b in legs:
        bad[2, [a, b]] = det[2, [b, a]]
    fixed, notes = fix_left_right(cams, bad)
    assert np.allclose(fixed, det) and len(notes) == 1 and "legs left/right exchanged" in notes[0]
    same, none = fix_left_right(cams, det)
    assert np.allclose(same, det) and none == []
    assert list(FLIP15[:3]) == [0, 1, 2]   # the flip permutation keeps neck, nose, mid_hip


def test_bench_reports_the_per_person_view_time():
    from pipeline.pose2d.bench import run

    figures = run(threads=1, repeats=2)
    assert 0 < figures["pose2d_ms_per_person_view_min"] <= figures["pose2d_ms_per_person_view"] < 10_000


def test_written_poses_go_to_the_view_folder_their_calibration_key_names(tmp_path):
    """A calibration keyed "5", "7" (not 0, 1): the estimated 2D poses must be written under
    pose_2d_ped/camera_5/ and camera_7/, which the importer reads back for the same views; they
    went to camera_0/ and camera_1/, folders no camera calibrates (the importer refused them)."""
    import shutil

    from pipeline.io.licampose import load_licampose
    from pipeline.io.licampose_bench import write_sequence
    from pipeline.pose2d.licampose import write_poses

    root = tmp_path / "seq"
    write_sequence(root, 1, persons=2, views=2)
    calib = json.loads((root / "calibration.json").read_text())
    (root / "calibration.json").write_text(json.dumps({"5": calib["0"], "7": calib["1"]}))
    for old, new in (("0", "5"), ("1", "7")):
        (root / "pose_2d_ped" / f"camera_{old}").rename(root / "pose_2d_ped" / f"camera_{new}")
    fr = load_licampose(root, 0)
    assert [c.name for c in fr.cameras] == ["camera_5", "camera_7"]
    out = tmp_path / "out"
    written = write_poses(out, fr, fr.det2d, fr.person_ids)
    assert sorted({p.parent.name for p in written}) == ["camera_5", "camera_7"]
    shutil.copy(root / "calibration.json", out / "calibration.json")
    back = load_licampose(out, 0)
    assert np.array_equal(back.person_ids, fr.person_ids)
    np.testing.assert_allclose(back.det2d, fr.det2d, atol=1e-3)
