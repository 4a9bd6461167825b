import numpy as np
import pytest

from pipeline.pose.samples import synthetic_sample
from pipeline.pose.volume import CubeConfig, cube_nodes, heatmap_volume, lidar_occupancy
from sim.geometry import Camera

CUBE = CubeConfig(grid=24)


def _noiseless():
    return synthetic_sample(seed=3, index=0, noise_px=0.0)


def test_cube_nodes_span_edge_with_configured_spacing():
    cfg = CubeConfig(edge=2.0, grid=64)
    nodes = cube_nodes([1.0, 2.0, 3.0], cfg)
    assert nodes.shape == (64, 64, 64, 3)
    assert np.allclose(nodes[0, 0, 0], [0.0, 1.0, 2.0]) and np.allclose(nodes[-1, -1, -1], [2.0, 3.0, 4.0])
    assert np.isclose(nodes[1, 0, 0, 0] - nodes[0, 0, 0, 0], 2.0 / 63)


def test_occupancy_marks_nearest_node_and_ignores_outside_and_nan():
    c = np.array([0.0, 0.0, 1.0])
    nodes = cube_nodes(c, CUBE)
    pts = np.stack([nodes[3, 4, 5] + 0.01, nodes[20, 1, 0], [5.0, 0, 1], [np.nan, 0, 0]])
    occ = lidar_occupancy(pts, c, CUBE)
    assert occ.sum() == 2 and occ[3, 4, 5] == 1 and occ[20, 1, 0] == 1
    assert lidar_occupancy(np.zeros((0, 3)), c, CUBE).sum() == 0


def test_heatmap_volume_peaks_at_the_joints():
    s = _noiseless()
    hm = heatmap_volume(s.cameras, s.det2d, s.center, CUBE)
    nodes = cube_nodes(s.center, CUBE).reshape(-1, 3)
    for j in range(15):
        peak = nodes[hm[j].argmax()]
        assert np.linalg.norm(peak - s.joints15[j]) < 1.5 * CUBE.spacing
        assert 0.5 < hm[j].max() <= 0.9 + 1e-6    # peak ~ detection score (0.9), never above


def test_view_without_detection_is_excluded_not_averaged_as_zero():
    s = _noiseless()
    det = s.det2d.copy()
    det[3] = np.nan
    det[3, :, 2] = 0.0
    with_missing = heatmap_volume(s.cameras, det, s.center, CUBE)
    three_views = heatmap_volume(s.cameras[:3], s.det2d[:3], s.center, CUBE)
    assert np.allclose(with_missing, three_views, atol=1e-6)
    four = heatmap_volume(s.cameras, s.det2d, s.center, CUBE)
    # the peaks keep their strength (a zero view would scale them by 3/4)
    assert np.allclose(with_missing.max(axis=(1, 2, 3)), four.max(axis=(1, 2, 3)), atol=0.1)


def test_nan_and_out_of_image_keypoints_are_ignored_per_joint():
    s = _noiseless()
    ref_det = s.det2d.copy()
    ref_det[0, 4] = [np.nan, np.nan, 0.0]
    ref = heatmap_volume(s.cameras, ref_det, s.center, CUBE)
    for bad in ([np.nan, 100.0, 0.9], [-40.0, 100.0, 0.9], [100.0, 1e5, 0.9]):
        det = s.det2d.copy()
        det[0, 4] = bad
        vol = heatmap_volume(s.cameras, det, s.center, CUBE)
        assert np.isfinite(vol).all()
        assert np.allclose(vol, ref, atol=1e-6)
    # joint 4 is still supported by the other three views
    assert ref[4].max() > 0.5


def test_cube_partly_outside_every_camera_and_behind_a_camera():
    s = _noiseless()
    # a narrow camera that sees only part of the cube, one behind the cube, one far to the side
    c = s.center
    narrow = Camera.look_at(c + [6.0, 0, 0], c + [0, 0.8, 0], 160, 120, 400.0)
    behind = Camera.look_at(c + [0.5, 0, 0], c + [3.0, 0, 0], 160, 120, 100.0)
    away = Camera.look_at(c + [0, 6.0, 0], c + [0, 12.0, 0], 160, 120, 100.0)
    cams = [narrow, behind, away]
    det = np.stack([np.concatenate([cam.project(s.joints15)[0], np.full((15, 1), 0.9)], 1) for cam in cams])
    vol = heatmap_volume(cams, det, c, CUBE)
    assert np.isfinite(vol).all()
    nodes = cube_nodes(c, CUBE).reshape(-1, 3)
    outside = np.ones(len(nodes), bool)
    for cam in cams:
        small = cam.scaled(CUBE.heatmap_scale)
        outside &= ~small.in_image(small.project(nodes)[0])
    assert outside.any() and (~outside).any()
    assert np.all(vol.reshape(15, -1)[:, outside] == 0)


def test_bad_det2d_shape_and_config_raise():
    s = _noiseless()
    with pytest.raises(ValueError, match="det2d"):
        heatmap_volume(s.cameras, s.det2d[:2], s.center, CUBE)
    with pytest.raises(ValueError, match="grid"):
        CubeConfig(grid=1)
    with pytest.raises(ValueError, match="edge"):
        CubeConfig(edge=0)


# --- the batched torch encoding against the former per-sample NumPy encoding --------------------
def _reference_heatmap_volume(cameras, det2d, center, cfg):
    """The per-sample NumPy + grid_sample implementation this project used before the batched
    torch encoding (kept here, verbatim in substance, as the definition the batch must match)."""
    import torch
    import torch.nn.functional as F

    det2d = np.asarray(det2d, dtype=np.float64)
    J, G = det2d.shape[1], cfg.grid
    ok = np.isfinite(det2d).all(-1) & (np.nan_to_num(det2d[..., 2]) > 0)
    for v, cam in enumerate(cameras):
        ok[v] &= cam.in_image(np.nan_to_num(det2d[v, :, :2], nan=-1e9))
    nodes = cube_nodes(center, cfg).reshape(-1, 3).astype(np.float32)
    total = torch.zeros((J, nodes.shape[0]))
    weights, insides = [], []
    margin = int(np.ceil(3 * cfg.sigma)) + 1
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * cfg.edge / 2
    for v, cam in enumerate(cameras):
        if not ok[v].any():
            continue
        cam_s = cam.scaled(cfg.heatmap_scale)
        uv, _ = cam_s.project(nodes)
        inside = cam_s.in_image(uv)
        if not inside.any():
            continue
        cuv, _ = cam_s.project(corners + np.asarray(center).reshape(3))
        if not np.isfinite(cuv).all():
            u0, u1, v0, v1 = 0, cam_s.width, 0, cam_s.height
        else:
            u0 = int(np.clip(np.floor(cuv[:, 0].min()) - margin, 0, cam_s.width))
            u1 = int(np.clip(np.ceil(cuv[:, 0].max()) + margin + 1, 0, cam_s.width))
            v0 = int(np.clip(np.floor(cuv[:, 1].min()) - margin, 0, cam_s.height))
            v1 = int(np.clip(np.ceil(cuv[:, 1].max()) + margin + 1, 0, cam_s.height))
        if u1 - u0 < 2 or v1 - v0 < 2:
            continue
        kp = np.nan_to_num((det2d[v, :, :2] + 0.5) * cfg.heatmap_scale - 0.5, nan=-1e9)
        scores = np.where(ok[v], det2d[v, :, 2], 0.0)
        us, vs = np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64)
        gu = np.exp(-((us[None, :] - kp[:, :1]) ** 2) / (2 * cfg.sigma ** 2))
        gv = np.exp(-((vs[None, :] - kp[:, 1:2]) ** 2) / (2 * cfg.sigma ** 2))
        hm = torch.from_numpy((scores[:, None, None] * gv[:, :, None] * gu[:, None, :]).astype(np.float32))
        g = np.stack([2 * (uv[:, 0] - u0) / (u1 - u0 - 1) - 1, 2 * (uv[:, 1] - v0) / (v1 - v0 - 1) - 1], -1)
        g = np.where(inside[:, None], g, -10.0).astype(np.float32)
        total += F.grid_sample(hm[None], torch.from_numpy(g)[None, None], mode="bilinear",
                               padding_mode="zeros", align_corners=True)[0, :, 0]
        weights.append(ok[v])
        insides.append(inside)
    if not weights:
        return np.zeros((J, G, G, G), dtype=np.float32)
    count = torch.from_numpy(np.stack(weights).T.astype(np.float32)) @ torch.from_numpy(
        np.stack(insides).astype(np.float32))
    total /= count.clamp_(min=1.0)
    return total.numpy().reshape(J, G, G, G)


def _reference_occupancy(points, center, cfg):
    occ = np.zeros((cfg.grid,) * 3, dtype=np.float32)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(1)]
    if len(pts) == 0:
        return occ
    idx = np.rint((pts - np.asarray(center, dtype=np.float64) + cfg.edge / 2) / cfg.spacing).astype(np.int64)
    idx = idx[((idx >= 0) & (idx < cfg.grid)).all(1)]
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = 1.0
    return occ


def _hard_batch():
    """Random samples with distortion, rigs of different sizes, a camera that sees part of the
    cube, one next to it, missing joints and views, and a sample without points."""
    out = []
    for i in range(6):
        s = synthetic_sample(seed=11, index=i, n_views=3 + i % 3)
        rng = np.random.default_rng(i)
        for cam in s.cameras:
            cam.dist = np.array([-0.10, 0.094, 0.001, -0.002, -0.017]) * rng.uniform(0.5, 1.5)
        det = s.det2d.copy()
        det[rng.uniform(size=det.shape[:2]) < 0.2] = [np.nan, np.nan, 0.0]
        det[0, 1] = [-40.0, 10.0, 0.9]                    # outside the image
        det[..., 2] = np.where(det[..., 2] > 0, rng.uniform(0.2, 1.0, det.shape[:2]), det[..., 2])
        s.det2d = det
        if i == 1:   # a narrow camera that sees part of the cube and one right next to it
            c = s.center
            s.cameras[0] = Camera.look_at(c + [6.0, 0, 0], c + [0, 0.8, 0], 160, 120, 400.0)
            s.cameras[1] = Camera.look_at(c + [0.5, 0, 0], c + [3.0, 0, 0], 160, 120, 100.0)
            for v in (0, 1):
                uv, _ = s.cameras[v].project(s.joints15)
                s.det2d[v] = np.concatenate([uv, np.full((15, 1), 0.7)], 1)
        if i == 2:
            s.points = s.points[:0]
            s.det2d[1] = [np.nan, np.nan, 0.0]
        out.append(s)
    return out


def test_batched_encoding_matches_the_numpy_reference():
    import torch

    from pipeline.pose.volume import heatmap_volumes, occupancy_volumes
    from sim.geometry import stack_cameras

    cube = CubeConfig(grid=16, sigma=2.5)
    samples = _hard_batch()
    cams = stack_cameras([s.cameras for s in samples])
    V = cams.num_views
    det = np.full((len(samples), V, 15, 3), np.nan)
    for b, s in enumerate(samples):
        det[b, :len(s.cameras)] = s.det2d
    centers = torch.tensor(np.stack([s.center for s in samples]))
    vol = heatmap_volumes(cams, torch.tensor(det), centers, cube).numpy()
    pts = np.concatenate([s.points for s in samples])
    bidx = np.concatenate([np.full(len(s.points), b) for b, s in enumerate(samples)])
    occ = occupancy_volumes(torch.tensor(pts), torch.tensor(bidx), centers, cube).numpy()
    for b, s in enumerate(samples):
        ref = _reference_heatmap_volume(s.cameras, s.det2d, s.center, cube)
        assert ref.max() > 0.1
        np.testing.assert_allclose(vol[b], ref, atol=2e-5)
        np.testing.assert_array_equal(occ[b, 0], _reference_occupancy(s.points, s.center, cube))
        # the one-sample API is the same code
        np.testing.assert_allclose(heatmap_volume(s.cameras, s.det2d, s.center, cube), vol[b], atol=1e-6)
    assert occ[2].sum() == 0 and occ[0].sum() > 0


def _width_across_ray_m(cube, distance):
    """Width (weighted std, metres) of a one-view heatmap volume across the viewing ray, for a joint
    at the cube centre seen by a camera `distance` m away along -x."""
    c = np.array([0.0, 0.0, 1.0])
    cam = Camera.look_at([distance, 0.0, 1.0], c, 1920, 1080, fx=1000.0)
    det = np.full((1, 15, 3), np.nan)
    det[0, :] = [*cam.project(c[None])[0][0], 1.0]
    hm = heatmap_volume([cam], det, c, cube)[0]
    g = cube.grid // 2
    prof = hm[g, :, g]                              # along world y, through the centre
    y = cube_nodes(c, cube)[g, :, g, 1] - c[1]
    return float(np.sqrt((prof * y ** 2).sum() / prof.sum()))


def test_metric_sigma_gives_the_same_evidence_width_at_any_distance():
    """sigma_m: the back-projected Gaussian has the same width in the cube for a near and a far
    camera (rig-invariant input); in pixel mode it grows with the distance."""
    metric = CubeConfig(grid=48, sigma_m=0.1)
    near, far = _width_across_ray_m(metric, 4.0), _width_across_ray_m(metric, 16.0)
    assert abs(near - 0.1) < 0.015 and abs(far - 0.1) < 0.015
    px = CubeConfig(grid=48, sigma=2.0)
    assert _width_across_ray_m(px, 16.0) > 2.5 * _width_across_ray_m(px, 4.0)
    with pytest.raises(ValueError, match="sigma_m"):
        CubeConfig(sigma_m=-1.0)


def test_lidar_stats_features_count_points_and_keep_their_sub_voxel_offset():
    import torch

    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.volume import occupancy_volumes

    cube = CubeConfig(grid=24, lidar_features="stats")
    c = np.array([0.0, 0.0, 1.0])
    node = cube_nodes(c, cube)[3, 4, 5]
    shift = np.array([0.2, -0.3, 0.1]) * cube.spacing
    pts = np.stack([node + shift, node + shift, node + shift, cube_nodes(c, cube)[10, 10, 10], [np.nan, 0, 0]])
    vol = occupancy_volumes(torch.tensor(pts), torch.zeros(len(pts), dtype=torch.int64),
                            torch.tensor(c[None]), cube)[0].numpy()
    assert vol.shape == (5, 24, 24, 24)
    np.testing.assert_array_equal(vol[0], lidar_occupancy(pts, c, CubeConfig(grid=24)))  # channel 0 = occupancy
    assert np.isclose(vol[1, 3, 4, 5], np.log1p(3) / np.log1p(16)) and np.isclose(vol[1, 10, 10, 10], np.log1p(1) / np.log1p(16))
    np.testing.assert_allclose(vol[2:, 3, 4, 5], [0.2, -0.3, 0.1], atol=1e-5)
    assert np.allclose(vol[2:, 10, 10, 10], 0, atol=1e-5) and vol[1].sum() > 0 and vol[:, 0, 0, 0].sum() == 0
    # the network takes as many LiDAR channels as the cube's features have
    est = PoseEstimator(PoseModelConfig(width=4), CubeConfig(grid=8, lidar_features="stats"))
    j, _ = est(torch.zeros(2, 5, 8, 8, 8), torch.zeros(2, 15, 8, 8, 8), torch.zeros(2, 3))
    assert j.shape == (2, 15, 3)
    with pytest.raises(ValueError, match="lidar_features"):
        CubeConfig(lidar_features="intensity")


def test_lidar_coords_features_carry_each_nodes_place_in_the_cube():
    import torch

    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.volume import cube_offsets, occupancy_volumes

    cube = CubeConfig(grid=8, lidar_features="coords")
    assert cube.lidar_channels == 4
    s = _noiseless()
    centers = torch.tensor(np.stack([s.center, s.center + [5.0, -3.0, 0.2]]))
    pts = np.concatenate([s.points, s.points + [5.0, -3.0, 0.2]])        # the same person, moved
    bidx = torch.tensor(np.repeat([0, 1], len(s.points)))
    vol = occupancy_volumes(torch.tensor(pts), bidx, centers, cube).numpy()
    assert vol.shape == (2, 4, 8, 8, 8)
    np.testing.assert_array_equal(vol[0, 0], lidar_occupancy(s.points, s.center, CubeConfig(grid=8)))
    # moving the person and its cube together changes nothing (the position is the cube's)
    np.testing.assert_array_equal(vol[0], vol[1])
    pos = np.moveaxis(cube_offsets(cube), -1, 0) / (cube.edge / 2)
    np.testing.assert_allclose(vol[0, 1:], pos, atol=1e-6)
    assert vol[0, 1:].min() == -1.0 and vol[0, 1:].max() == 1.0 and vol[0, 1, 0, 5, 7] == -1.0
    # no points: empty occupancy, the node positions still there
    empty = occupancy_volumes(torch.zeros((0, 3), dtype=torch.float64), torch.zeros(0, dtype=torch.int64),
                              centers[:1], cube).numpy()
    assert empty[0, 0].sum() == 0
    np.testing.assert_array_equal(empty[0, 1:], vol[0, 1:])
    # deterministic, and the network takes the four channels
    again = occupancy_volumes(torch.tensor(pts), bidx, centers, cube).numpy()
    np.testing.assert_array_equal(vol, again)
    est = PoseEstimator(PoseModelConfig(width=4, modality="lidar_only"), cube)
    j, _ = est(torch.from_numpy(vol), torch.zeros(2, 15, 8, 8, 8), centers.float())
    assert j.shape == (2, 15, 3)
