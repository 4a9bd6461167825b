"""The person-facing cube orientation (pipeline.pose.orient, `cube.orient: facing`)."""
import math

import numpy as np
import pytest
import torch

from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.orient import facing_yaw, view_angles
from pipeline.pose.predict import predict, predict_many
from pipeline.pose.samples import PersonSample, rotate_sample_z, synthetic_sample
from pipeline.pose.train import AugmentConfig, TrainConfig, augment, fit_many
from pipeline.pose.volume import CubeConfig
from sim.rng import rng_for
from sim.skeleton import J15


def _label_yaw(joints):
    """Forward yaw from the 3D labels: DESIGN.md's cross(neck -> mid_hip, neck -> l_shoulder)."""
    neck = joints[J15["neck"]]
    f = np.cross(joints[J15["mid_hip"]] - neck, joints[J15["l_shoulder"]] - neck)
    return math.atan2(f[1], f[0])


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_facing_is_the_labels_forward_and_turns_with_the_world():
    for i in range(6):
        s = synthetic_sample(seed=2, index=i)
        yaw = facing_yaw(s.cameras, s.det2d, origin=s.center)
        assert abs(_wrap(yaw - _label_yaw(s.joints15))) < np.radians(15), i
        for angle in (0.7, 2.5, -1.9):
            r = rotate_sample_z(s, angle)
            assert abs(_wrap(facing_yaw(r.cameras, r.det2d, origin=r.center) - yaw - angle)) < 1e-6


def test_facing_is_unknown_without_two_views_of_shoulders_or_hips():
    s = synthetic_sample(seed=2, index=0)
    det = np.array(s.det2d, copy=True)
    det[1:] = [np.nan, np.nan, 0.0]                  # one view left
    assert math.isnan(facing_yaw(s.cameras, det))
    det = np.array(s.det2d, copy=True)
    det[:, [J15["l_shoulder"], J15["l_hip"]]] = [np.nan, np.nan, 0.0]
    assert math.isnan(facing_yaw(s.cameras, det))
    det[:, J15["l_hip"]] = s.det2d[:, J15["l_hip"]]  # the hips alone suffice
    assert math.isfinite(facing_yaw(s.cameras, det))
    assert math.isnan(facing_yaw([], np.zeros((0, 15, 3))))


def test_config_rejects_an_unknown_orientation():
    with pytest.raises(ValueError, match="orient"):
        CubeConfig(orient="north")
    with pytest.raises(ValueError, match="orient_jitter"):
        CubeConfig(orient="facing", orient_jitter=-1)


def test_training_views_face_x_within_the_jitter():
    cube = CubeConfig(grid=8, orient="facing", orient_jitter=20.0)
    aug = AugmentConfig(det_noise_px=0.0, keypoint_drop=0.0, view_drop=0.0, no_camera=0.0)
    for i in range(8):
        s = synthetic_sample(seed=3, index=i)
        out = augment(s, aug, rng_for(0, "t", i), cube)
        assert abs(_wrap(facing_yaw(out.cameras, out.det2d, origin=out.center))) <= np.radians(20) + 1e-6
        # the labels moved with the cameras, and meta says how
        R, c = out.meta["world_rotation"], out.meta["world_pivot"]
        assert np.allclose((s.joints15 - c) @ R.T + c, out.joints15)
    # world axes: the full circle
    yaws = [facing_yaw(*(lambda o: (o.cameras, o.det2d))(augment(synthetic_sample(seed=3, index=0), aug,
                                                                   rng_for(1, "t", i))))
            for i in range(16)]
    assert np.ptp(yaws) > np.radians(120)


def _random_net(cube, modality="fused"):
    torch.manual_seed(0)
    est = PoseEstimator(PoseModelConfig(name="fast", width=4, modality=modality), cube)
    with torch.no_grad():
        for p in est.parameters():
            p.normal_(0, 0.3)
    return est.eval()


def test_facing_predictions_turn_with_the_world_for_any_network():
    """What the facing frame buys: the network sees a person the same way whatever way it faces, so
    even an untrained network's prediction turns with the world; in world axes it does not."""
    s = synthetic_sample(seed=4, index=1)
    angle = 1.3
    r = rotate_sample_z(s, angle)
    c = np.asarray(s.center)
    Rz = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    for orient, equivariant in (("facing", True), ("world", False)):
        est = _random_net(CubeConfig(grid=16, orient=orient))
        j0, _ = predict(est, [s])
        j1, _ = predict(est, [r])
        err = np.abs((j0[0] - c) @ Rz.T + c - j1[0]).max()
        assert (err < 2e-3) == equivariant, (orient, err)


def test_tta_views_spread_over_the_jitter_around_the_facing():
    cube = CubeConfig(grid=8, orient="facing", orient_jitter=30.0)
    samples = [synthetic_sample(seed=5, index=i) for i in range(3)]
    a = view_angles(samples, cube, 6)
    for i, s in enumerate(samples):
        yaw = facing_yaw(s.cameras, s.det2d, origin=s.center)
        assert abs(_wrap(a[0, i] + yaw)) < 1e-9                  # view 0: the plain facing frame
        turns = _wrap(a[:, i] + yaw)
        assert np.abs(turns).max() <= np.radians(30) + 1e-9 and len(np.unique(np.round(turns, 9))) == 6
    assert np.allclose(view_angles(samples, CubeConfig(grid=8), 4)[:, 0], np.arange(4) * np.pi / 2)


def test_a_lidar_only_model_takes_its_facing_from_the_points_not_the_2d(tmp_path):
    """A LiDAR-only model trained beside a fused one under `facing` must get exactly the weights it
    gets alone (its views come from its points: no 2D detection leaks into it), and the 2D
    detections must not change them."""
    samples = [synthetic_sample(seed=5, index=i, n_points=80) for i in range(8)]
    cfg = TrainConfig(epochs=1, batch_size=4, seed=1, progress=False)
    lid = PoseModelConfig(name="fast", width=4, modality="lidar_only")
    facing = CubeConfig(grid=8, orient="facing")
    both = fit_many(samples, {"fused": (PoseModelConfig(name="fast", width=4), tmp_path / "f.pt"),
                              "lidar": (lid, tmp_path / "l.pt")}, facing, cfg)
    blinded = [PersonSample(points=s.points, center=s.center, cameras=s.cameras,
                            det2d=np.full_like(s.det2d, np.nan), joints15=s.joints15) for s in samples]
    alone = fit_many(blinded, {"lidar": (lid, tmp_path / "l_alone.pt")}, facing, cfg)
    world = fit_many(samples, {"lidar": (lid, tmp_path / "l_world.pt")}, CubeConfig(grid=8), cfg)
    same = [torch.equal(a, b) for a, b in zip(both["lidar"][0].state_dict().values(),
                                               alone["lidar"][0].state_dict().values())]
    assert all(same)
    assert not all(torch.equal(a, b) for a, b in zip(both["lidar"][0].state_dict().values(),
                                                      world["lidar"][0].state_dict().values()))
    p = predict_many({"fused": both["fused"][0].eval(), "lidar": both["lidar"][0].eval()}, samples[:3], tta_views=2)
    q = predict(alone["lidar"][0].eval(), blinded[:3], tta_views=2)
    assert np.allclose(p["lidar"][0], q[0], atol=1e-6)


def test_lidar_only_predictions_turn_with_the_world_under_facing():
    s = synthetic_sample(seed=4, index=2, n_points=300)
    angle = -2.1
    r = rotate_sample_z(s, angle)
    c = np.asarray(s.center)
    Rz = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    est = _random_net(CubeConfig(grid=16, orient="facing"), modality="lidar_only")
    j0, _ = predict(est, [s])
    j1, _ = predict(est, [r])
    assert np.abs((j0[0] - c) @ Rz.T + c - j1[0]).max() < 2e-3
