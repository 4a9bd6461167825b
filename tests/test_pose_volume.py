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
