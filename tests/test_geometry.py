"""Projection against hand-computed points, with and without distortion (numpy and torch)."""
import numpy as np
import pytest
import torch

from sim.geometry import Camera, look_at_rotation, lidar_look_at, project_points, undistort_normalized


def simple_camera(dist=None):
    # camera at the origin looking along world +y, image up = world +z
    return Camera(K=[[1000, 0, 640], [0, 1000, 360], [0, 0, 1]],
                  R=[[1, 0, 0], [0, 0, -1], [0, 1, 0]], t=[0, 0, 0], width=1280, height=720,
                  dist=np.zeros(5) if dist is None else dist)


def test_pinhole_projection_hand_computed():
    cam = simple_camera()
    X = np.array([[0.0, 10.0, 0.0], [1.0, 10.0, 0.0], [0.0, 5.0, 1.0]])
    uv, depth = cam.project(X)
    # x_cam = X, y_cam = -Z, z_cam = Y  ->  u = 1000 * x/z + 640, v = 1000 * (-Z)/Y + 360
    np.testing.assert_allclose(uv, [[640, 360], [740, 360], [640, 160]], atol=1e-9)
    np.testing.assert_allclose(depth, [10, 10, 5])


def test_distortion_hand_computed():
    k1, k2, p1, p2, k3 = 0.1, 0.01, 0.001, 0.002, 0.0
    cam = simple_camera([k1, k2, p1, p2, k3])
    X = np.array([[2.0, 10.0, -1.0]])  # normalised x = 0.2, y = 0.1
    x, y = 0.2, 0.1
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    uv, _ = cam.project(X)
    np.testing.assert_allclose(uv[0], [1000 * xd + 640, 1000 * yd + 360], atol=1e-9)
    # undistortion inverts it, and pixel rays point back at the point
    np.testing.assert_allclose(undistort_normalized(np.array([[xd, yd]]), cam.dist), [[x, y]], atol=1e-9)
    ray = cam.pixel_rays(uv)[0]
    np.testing.assert_allclose(ray, X[0] / np.linalg.norm(X[0]), atol=1e-8)


def test_behind_camera_is_nan_and_torch_matches_numpy():
    cam = simple_camera([0.05, 0, 0, 0, 0])
    X = np.array([[0.5, 4.0, 0.3], [0.0, -3.0, 0.0]])
    uv, depth = cam.project(X)
    assert np.isnan(uv[1]).all() and depth[1] < 0
    uvt, _ = cam.project(torch.tensor(X, dtype=torch.float64, requires_grad=True))
    np.testing.assert_allclose(uvt.detach().numpy()[0], uv[0], atol=1e-9)
    assert torch.isnan(uvt[1]).all()


def test_look_at_and_scaled_camera():
    cam = Camera.look_at([0, -10, 2], [0, 0, 1], width=640, height=480, fx=500)
    uv, d = cam.project(np.array([[0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(uv[0], [319.5, 239.5], atol=1e-9)
    np.testing.assert_allclose(cam.center, [0, -10, 2], atol=1e-12)
    # a point above the target is higher in the image (smaller v)
    uv2, _ = cam.project(np.array([[0.0, 0.0, 2.0]]))
    assert uv2[0, 1] < uv[0, 1]
    small = cam.scaled(0.25)
    uv_s, _ = small.project(np.array([[0.3, 0.2, 1.4]]))
    uv_f, _ = cam.project(np.array([[0.3, 0.2, 1.4]]))
    np.testing.assert_allclose(uv_s, (uv_f + 0.5) * 0.25 - 0.5, atol=1e-9)
    R = look_at_rotation([0, 0, 0], [1, 0, 0])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_lidar_look_at_axes():
    T = lidar_look_at([0, 0, 1], [10, 0, 1])
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0], atol=1e-12)  # x forward
    np.testing.assert_allclose(T[:3, 1], [0, 1, 0], atol=1e-12)  # y left
    np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-12)  # z up
    with pytest.raises(ValueError):
        look_at_rotation([1, 1, 1], [1, 1, 1])


# --- the batched torch camera model -------------------------------------------------------------
def _rigs():
    """Two rigs of different sizes with strong distortion (basketball-like lens)."""
    from pipeline.pose.samples import synthetic_cameras

    dist = [-0.10, 0.094, 0.001, -0.002, -0.017]
    a = synthetic_cameras([0.5, -1.0, 1.0], n_views=4, rng=np.random.default_rng(3))
    b = synthetic_cameras([-2.0, 1.0, 1.0], n_views=2, rng=np.random.default_rng(4), width=320, height=200)
    for c in a + b:
        c.dist = np.asarray(dist, dtype=np.float64)
    return [a, b]


def test_batched_projection_matches_numpy_per_camera():
    from sim.geometry import stack_cameras

    rigs = _rigs()
    cams = stack_cameras(rigs)
    assert cams.K.shape == (2, 4, 3, 3) and cams.valid.tolist() == [[True] * 4, [True, True, False, False]]
    rng = np.random.default_rng(0)
    X = rng.uniform(-1.5, 1.5, (2, 50, 3)) + np.array([[0.5, -1.0, 1.0], [-2.0, 1.0, 1.0]])[:, None]
    X[0, 0] = rigs[0][0].center + 0.0  # a point at a camera centre: NaN there
    uv, depth = cams.project(torch.tensor(X))
    for b, rig in enumerate(rigs):
        for v, cam in enumerate(rig):
            ref, d = cam.project(X[b])
            np.testing.assert_allclose(uv[b, v].numpy(), ref, atol=1e-6, equal_nan=True)
            np.testing.assert_allclose(depth[b, v].numpy(), d, atol=1e-9)
            inside = cams.in_image(uv)[b, v].numpy()
            np.testing.assert_array_equal(inside, cam.in_image(ref))
    assert np.isnan(uv[0, 0, 0].numpy()).all()
    assert not cams.in_image(uv)[1, 2:].any()  # padding views see nothing
    # the scaled batch is Camera.scaled view by view (heatmap resolution)
    small = cams.scaled(0.25)
    uv_s, _ = small.project(torch.tensor(X))
    for b, rig in enumerate(rigs):
        for v, cam in enumerate(rig):
            s = cam.scaled(0.25)
            assert small.size[b, v].tolist() == [s.width, s.height]
            np.testing.assert_allclose(uv_s[b, v].numpy(), s.project(X[b])[0], atol=1e-6, equal_nan=True)
    assert small.size[1, 2:].abs().sum() == 0


def test_batched_projection_gradcheck():
    from sim.geometry import stack_cameras

    cams = stack_cameras([_rigs()[0][:2]])
    X = torch.tensor([[[0.3, -0.8, 1.2], [1.0, -1.5, 0.4]]], dtype=torch.float64, requires_grad=True)
    dist = cams.dist.clone().requires_grad_(True)
    K = cams.K.clone().requires_grad_(True)

    def f(X, K, dist):
        from sim.geometry import project_batched

        return project_batched(X[:, None], K, cams.R, cams.t, dist)[0]

    assert torch.autograd.gradcheck(f, (X, K, dist))


def test_world_rotation_repose_keeps_pixels():
    from sim.geometry import rotation_z, stack_cameras

    rig = _rigs()[0]
    X = np.array([[0.2, -0.9, 1.4], [0.9, -1.2, 0.3]])
    c, Rz = np.array([0.5, -1.0, 1.0]), rotation_z(0.7)
    Xr = (X - c) @ Rz.T + c
    cams = stack_cameras([rig]).with_world_rotated(torch.tensor(Rz)[None], torch.tensor(c)[None])
    uv, _ = cams.project(torch.tensor(Xr)[None])
    for v, cam in enumerate(rig):
        np.testing.assert_allclose(uv[0, v].numpy(), cam.project(X)[0], atol=1e-6)
        np.testing.assert_allclose(cam.with_world_rotated(Rz, c).project(Xr)[0], cam.project(X)[0], atol=1e-6)
    back = cams.camera(0, 1)
    np.testing.assert_allclose(back.project(Xr)[0], rig[1].project(X)[0], atol=1e-6)


def test_box_frame_round_trip_numpy_and_torch():
    """to_box_frame / from_box_frame: a box facing +y sees a point 1 m north of its centre straight
    ahead (x) and one 1 m west to its left (y); z moves with a 3D centre only; the round trip
    returns the points (NumPy and torch, batched yaws)."""
    from sim.geometry import from_box_frame, rotation_z, to_box_frame

    centre = np.array([2.0, -1.0, 0.9])
    local = to_box_frame(np.array([[2.0, 0.0, 1.5], [1.0, -1.0, 0.9]]), np.pi / 2, centre)
    np.testing.assert_allclose(local, [[1.0, 0.0, 0.6], [0.0, 1.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(to_box_frame(np.array([[2.0, 0.0, 1.5]]), np.pi / 2, centre[:2]),
                               [[1.0, 0.0, 1.5]], atol=1e-12)
    rng = np.random.default_rng(0)
    pts, yaw = rng.normal(0, 5, (6, 3)), rng.uniform(-4, 4, 6)
    for c in (None, centre, centre[:2]):
        back = from_box_frame(to_box_frame(pts, yaw, c), yaw, c)
        np.testing.assert_allclose(back, pts, atol=1e-12)
    # the same rotation as the matrix form: world offset = R_z(yaw) @ local
    np.testing.assert_allclose(from_box_frame(pts, yaw), np.einsum("nij,nj->ni", rotation_z(yaw), pts), atol=1e-12)
    tp, ty, tc = torch.tensor(pts), torch.tensor(yaw), torch.tensor(centre)
    t_local = to_box_frame(tp, ty, tc)
    np.testing.assert_allclose(t_local.numpy(), to_box_frame(pts, yaw, centre), atol=1e-12)
    np.testing.assert_allclose(from_box_frame(t_local, ty, tc).numpy(), pts, atol=1e-12)


def test_undistortion_inverts_strong_lenses_to_the_image_corners():
    """The fixed-point inverse stalled or diverged towards the corners of strong lenses (the
    heterogeneous preset's wide angle was 138 px off at its corners, a pincushion lens diverged):
    every pixel of such cameras now maps back onto its distorted position, per view as well, and
    a point's result does not depend on the other points undistorted with it."""
    from sim.geometry import _distort_xy

    lenses = np.array([[-0.28, 0.07, 0.0005, -0.0003, 0.0],     # heterogeneous node1, fx 520, 1280x960
                       [0.085, 0.056, 0.0, -0.001, 0.0],        # pincushion (a drawn random rig's)
                       [-0.1, 0.02, 0.0, 0.0, 0.0]])            # gentle: the fixed point suffices
    fx, cx, cy = 520.0, 639.5, 479.5
    uu, vv = np.meshgrid(np.linspace(0, 1279, 41), np.linspace(0, 959, 31))
    xd = np.stack([(uu - cx) / fx, (vv - cy) / fx], -1).reshape(-1, 2)      # corners at r 1.54
    views = np.broadcast_to(xd, (3,) + xd.shape)
    xu = undistort_normalized(views, lenses)
    assert np.isfinite(xu).all()
    a, b = _distort_xy(xu[..., 0], xu[..., 1], lenses)
    assert np.abs(np.stack([a, b], -1) - views).max() * fx < 1e-6             # pixels
    for v in range(3):                                     # one lens at a time, and point by point
        np.testing.assert_array_equal(undistort_normalized(xd, lenses[v]), xu[v])
    np.testing.assert_array_equal(undistort_normalized(xd[-1:], lenses[0])[0], xu[0, -1])
    # the wide lens's corners lie far outside (barrel: r_u > r_d), not where the old iterate stalled
    assert np.hypot(*xu[0, -1]) > 1.8


def test_undistortion_is_nan_where_the_lens_model_maps_nothing():
    """k1 = -0.4 alone folds at r = 0.91 (r_d at most 0.61): a distorted point beyond that has no
    ray in the model, so it is NaN (a missing detection for DLT), not a wrong ray; points inside
    stay exact."""
    from sim.geometry import _distort_xy

    d = np.array([-0.4, 0.0, 0.0, 0.0, 0.0])
    xu = undistort_normalized(np.array([[0.3, 0.0], [0.7, 0.0]]), d)
    assert np.isfinite(xu[0]).all() and np.isnan(xu[1]).all()
    a, _ = _distort_xy(xu[:1, 0], xu[:1, 1], d)
    assert abs(a[0] - 0.3) < 1e-10


def test_projection_is_nan_beyond_the_lens_fold():
    """k1 = -0.4 folds at r = 0.91: a point at r = 1.3 (52 deg off-axis) would by the polynomial
    land at r_d = 0.42, well inside the image, though no real lens images it there. It projects to
    NaN (not visible), in NumPy, in torch and batched alike; points on the branch are unchanged."""
    from sim.geometry import CameraTensors, stack_cameras

    cam = Camera(K=np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), R=np.eye(3), t=np.zeros(3),
                 dist=np.array([-0.4, 0.0, 0.0, 0.0, 0.0]), width=640, height=480)
    X = np.array([[0.5, 0.0, 1.0], [1.3, 0.0, 1.0], [0.0, 0.85, 1.0], [0.0, 0.95, 1.0]])
    uv, depth = cam.project(X)
    r2 = np.array([0.25, 0.7225])
    expect = 320 + 500 * 0.5 * (1 - 0.4 * 0.25), 240 + 500 * 0.85 * (1 - 0.4 * 0.7225)
    np.testing.assert_allclose([uv[0, 0], uv[2, 1]], expect, atol=1e-9)
    assert np.isnan(uv[[1, 3]]).all() and np.isfinite(uv[[0, 2]]).all()
    assert np.all(depth == 1.0)                                     # depth stays a depth
    np.testing.assert_array_equal(np.isnan(cam.project(torch.tensor(X))[0].numpy()), np.isnan(uv))
    # batched, with a second, gentle camera in which every point is visible
    gentle = Camera(K=cam.K, R=cam.R, t=cam.t, dist=np.array([-0.05, 0, 0, 0, 0.0]), width=640, height=480)
    cams = stack_cameras([[cam, gentle]], dtype=torch.float64)
    Xt = torch.tensor(X)[None].requires_grad_(True)
    uvb, _ = cams.project(Xt)
    assert torch.isnan(uvb[0, 0, [1, 3]]).all() and torch.isfinite(uvb[0, 1]).all()
    np.testing.assert_allclose(uvb[0, 0, [0, 2]].detach().numpy(), uv[[0, 2]], atol=1e-9)
    uvb[torch.isfinite(uvb)].sum().backward()
    assert torch.isfinite(Xt.grad).all()


def test_lens_branch_is_the_first_increasing_stretch_of_the_radial_model():
    """on_lens_branch(s) must mean radial_slope > 0 on all of [0, s], also for lenses whose slope
    turns positive again further out (k3 > 0): a point beyond such a second turn is still beyond
    the fold. Checked against a dense scan on 2,000 random lenses, in NumPy and torch."""
    from sim.geometry import on_lens_branch, radial_slope

    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 20.0, 4001)
    lenses = np.c_[rng.normal(0, 0.6, 2000), rng.normal(0, 0.4, 2000), np.zeros((2000, 2)),
                   rng.normal(0, 0.1, 2000) * (rng.random(2000) < 0.5)]
    got = on_lens_branch(np.broadcast_to(s, (2000, len(s))), lenses)
    slopes = np.stack([radial_slope(d, s) for d in lenses])
    want = np.logical_and.accumulate(slopes > 0, axis=1)
    # the scan's grid cannot resolve a slope that dips below 0 between two of its points
    disagree = got != want
    assert disagree.sum() <= 5, disagree.sum()
    assert (got & ~want).sum() <= 5                      # the guard only errs between grid points
    regained = (~want) & (slopes > 0)                    # beyond a fold, slope positive again
    assert regained.any() and not got[regained].any()
    gt = on_lens_branch(torch.tensor(np.broadcast_to(s, (2000, len(s))).copy()), torch.tensor(lenses))
    np.testing.assert_array_equal(gt.numpy(), got)
