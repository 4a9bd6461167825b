import math

import numpy as np
import pytest

from sim.geometry import lidar_look_at, pose_matrix, rotation_z
from sim.lidar import (Lidar, LidarModelConfig, LidarNoiseConfig, Mid100Config, MultilinePattern, RandomPattern,
                       RosettePattern, depth_image_hits, fov_coverage, lidar_config, lidar_rng, make_pattern,
                       rosette_directions, scan_depth_image, scan_rig)
from sim.raycast import make_raycaster


def wall(x, half=30.0, normal_tilt_deg=0.0):
    """A square wall facing -x at distance x, optionally turned about z by normal_tilt_deg."""
    v = np.array([[0, -half, -half], [0, half, -half], [0, half, half], [0, -half, half]], float)
    v = v @ rotation_z(math.radians(normal_tilt_deg)).T + [x, 0, 0]
    return v.astype(np.float32), np.array([[0, 2, 1], [0, 3, 2]])


def exact(noise_enabled=False, **kw):
    return LidarNoiseConfig(enabled=noise_enabled, **kw)


def angle_off_boresight(d):
    d = np.asarray(d, dtype=np.float64)
    return np.degrees(np.arctan2(np.hypot(d[:, 1], d[:, 2]), d[:, 0]))


def test_rosette_follows_the_paper_equation_and_cache_slices_it():
    pattern = RosettePattern(integration_s=0.1)
    blocks = pattern.blocks(np.random.default_rng(5))
    b = blocks[0]
    assert len(b.dirs) == 10_000  # 100,000 points/s x 0.1 s
    theta0 = 0.0017 * b.offset
    direct = rosette_directions(np.arange(10_000), theta0)
    np.testing.assert_allclose(b.dirs, direct, atol=2e-6)
    # r = alpha cos(3.825 theta): the off-boresight angle is |r|, the polar angle theta
    theta = theta0 + 0.0017 * np.arange(10_000)
    r = 19.2 * np.cos(3.825 * theta)
    np.testing.assert_allclose(angle_off_boresight(b.dirs), np.abs(r), atol=1e-3)
    polar = np.arctan2(b.dirs[:, 2], b.dirs[:, 1])
    far = np.abs(r) > 1
    expected = np.where(r >= 0, theta, theta + np.pi)
    np.testing.assert_allclose(np.angle(np.exp(1j * (polar - expected)))[far], 0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(b.dirs, axis=1), 1, atol=1e-6)
    np.testing.assert_allclose(b.times[[0, -1]], [0, 9_999 / 1e5], rtol=1e-6)


def test_rosette_start_angle_is_seeded():
    p = RosettePattern()
    a, _ = p.sample(np.random.default_rng(1))
    b, _ = p.sample(np.random.default_rng(1))
    c, _ = p.sample(np.random.default_rng(2))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_coverage_grows_with_integration_time():
    rng = np.random.default_rng(0)
    cover = [fov_coverage(RosettePattern(integration_s=t).sample(rng)[0])
             for t in (0.05, 0.1, 0.2, 0.5, 1.0, 1.4)]
    assert all(b > a for a, b in zip(cover, cover[1:]))
    assert 0.2 < cover[1] < 0.5   # 0.1 s: a fraction of the FOV (~32-line equivalent)
    assert cover[-1] > 0.98       # 1.4 s: nearly all of it


def test_mid100_is_three_yawed_units():
    p = make_pattern(lidar_config(model="mid100"))
    dirs, times = p.sample(np.random.default_rng(0))
    assert len(dirs) == 30_000 and len(times) == 30_000
    az = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))
    el = np.degrees(np.arcsin(dirs[:, 2]))
    assert az.min() == pytest.approx(-49.2, abs=0.3) and az.max() == pytest.approx(49.2, abs=0.3)
    assert np.abs(el).max() <= 19.2 + 1e-3


def test_multiline_and_random_patterns():
    m = MultilinePattern(channels=16, vertical_fov_deg=(-15, 15), horizontal_fov_deg=360,
                         horizontal_resolution_deg=1.0)
    dirs, times = m.sample(np.random.default_rng(0))
    assert len(dirs) == 16 * 360
    el = np.round(np.degrees(np.arcsin(dirs[:, 2])), 4)
    np.testing.assert_allclose(np.unique(el), np.linspace(-15, 15, 16), atol=1e-3)
    az = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))
    assert len(np.unique(np.round(az, 3))) == 360  # no duplicated column at +-180
    assert times.min() == 0 and times.max() < 0.1
    r = RandomPattern(horizontal_fov_deg=60, vertical_fov_deg=(-10, 20), rate_hz=50_000)
    dirs, _ = r.sample(np.random.default_rng(0))
    assert len(dirs) == 5_000
    az = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))
    el = np.degrees(np.arcsin(dirs[:, 2]))
    assert az.min() >= -30 and az.max() <= 30 and el.min() >= -10 and el.max() <= 20
    assert az.min() < -29 and el.max() > 19  # fills the window


@pytest.mark.parametrize("kwargs, key", [
    (dict(fov_deg=-3), "lidar.fov_deg"), (dict(model="hdl64"), "lidar.model: unknown model"),
    (dict(integration_s=0), "lidar.integration_s"),
    (dict(model="multiline", channels=0), "lidar.channels"),
    (dict(model="multiline", vertical_fov_deg=(10, -10)), "lidar.vertical_fov_deg"),
    (dict(model="mid40", channels=32), "lidar.channels: unknown key"),   # not a Mid-40 key
    (dict(model="random", mid100_yaws_deg=[0.0]), "lidar.mid100_yaws_deg: unknown key"),
    (dict(noise=LidarNoiseConfig(range_sigma_m=-1)), "noise.range_sigma_m"),
    (dict(noise=LidarNoiseConfig(dropout_prob=1.0)), "noise.dropout_prob"),
])
def test_config_validation_names_the_key(kwargs, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        lidar_config(**kwargs).validate()


def test_each_model_schema_holds_only_its_own_keys_and_conf_files_match():
    import dataclasses

    import yaml

    from sim.lidar import LIDAR_MODELS

    assert set(LIDAR_MODELS) >= {"mid40", "mid100", "multiline", "random"}
    fields = {m: {f.name for f in dataclasses.fields(cls)} for m, cls in LIDAR_MODELS.items()}
    assert "channels" not in fields["mid40"] and "fov_deg" not in fields["multiline"]
    assert "mid100_yaws_deg" in fields["mid100"] and "mid100_yaws_deg" not in fields["mid40"]
    root = __import__("pathlib").Path(__file__).resolve().parents[1] / "conf" / "lidar"
    for model, cls in LIDAR_MODELS.items():
        data = yaml.safe_load((root / f"{model}.yaml").read_text())
        assert set(data) == fields[model], model          # the conf file lists exactly its keys
        cfg = LidarModelConfig.from_mapping(data, "lidar")
        assert type(cfg) is cls and cfg.make_pattern().num_rays > 0
        # one set of defaults: the conf file spells out the schema's, it does not differ from them
        from sim.config import to_plain

        assert to_plain(cfg) == to_plain(cls()), model


def test_exact_scan_hits_the_wall_in_world_frame():
    caster = make_raycaster("open3d").build([wall(10.0)])
    pose = pose_matrix(rotation_z(0.0), [0.0, 0.0, 1.5])
    lidar = Lidar("l0", pose, RosettePattern(), exact())
    scan = lidar.scan(caster, np.random.default_rng(0))
    assert len(scan) == 10_000  # every ray hits the wall
    np.testing.assert_allclose(scan.points[:, 0], 10.0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(scan.points - [0, 0, 1.5], axis=1), scan.range,
                               rtol=1e-5)
    assert scan.points.dtype == np.float32 and scan.mesh_id.dtype == np.int32
    assert (scan.mesh_id == 0).all()
    # a pose turned away from the wall sees nothing: misses give no points
    away = Lidar("l1", pose_matrix(rotation_z(np.pi), [0, 0, 1.5]), RosettePattern(), exact())
    assert len(away.scan(caster, np.random.default_rng(0))) == 0


def test_moving_a_lidar_updates_its_cached_rays():
    caster = make_raycaster("open3d").build([wall(10.0)])
    lidar = Lidar("l0", np.eye(4), RosettePattern(), exact())
    first = lidar.scan(caster, np.random.default_rng(0))
    lidar.pose = pose_matrix(np.eye(3), [4.0, 0.0, 0.0])
    moved = lidar.scan(caster, np.random.default_rng(0))
    np.testing.assert_allclose(moved.range, first.range * 0.6, rtol=1e-5)  # wall 6 m, not 10


def test_lidar_look_at_pose_points_at_target():
    caster = make_raycaster("open3d").build([wall(12.0)])
    lidar = Lidar("l0", lidar_look_at([0, 0, 0], [12, 3, 0]), RosettePattern(), exact())
    scan = lidar.scan(caster, np.random.default_rng(0))
    centre = scan.points.mean(axis=0)
    assert centre[1] == pytest.approx(3.0, abs=0.5) and abs(centre[2]) < 0.5


def test_range_noise_is_gaussian_with_the_configured_sigma_and_seeded():
    caster = make_raycaster("open3d").build([wall(20.0)])
    noise = LidarNoiseConfig(range_sigma_m=0.02, dropout_prob=0.0)
    lidar = Lidar("l0", np.eye(4), RosettePattern(), noise)
    clean = Lidar("l0", np.eye(4), RosettePattern(), exact())
    a = lidar.scan(caster, np.random.default_rng(7))
    ref = clean.scan(caster, np.random.default_rng(7))  # same start angle: same rays
    assert len(a) == len(ref)
    residual = a.range - ref.range
    assert residual.std() == pytest.approx(0.02, rel=0.05) and abs(residual.mean()) < 2e-3
    b = lidar.scan(caster, np.random.default_rng(7))
    np.testing.assert_array_equal(a.points, b.points)


def test_dropout_range_limit_and_incidence():
    # reflectivity 0.1, spec: detected to 90 m at normal incidence
    def kept(distance, tilt=0.0, dropout=0.0):
        caster = make_raycaster("open3d").build([wall(distance, half=200, normal_tilt_deg=tilt)])
        lidar = Lidar("l", np.eye(4), RosettePattern(), LidarNoiseConfig(dropout_prob=dropout))
        return lidar.scan(caster, np.random.default_rng(0), reflectivity=[0.1])

    assert len(kept(50)) == 10_000
    assert len(kept(150)) == 0                       # beyond the detection range
    random_drop = len(kept(50, dropout=0.2)) / 10_000
    assert random_drop == pytest.approx(0.8, abs=0.02)
    facing, grazing = kept(80), kept(80, tilt=65)
    assert len(grazing) < 0.5 * len(facing)          # grazing returns drop first
    # intensity: reflectivity x cos(incidence) with range falloff
    near, far = kept(10), kept(40)
    assert near.intensity.mean() > far.intensity.mean() > 0
    assert near.intensity.max() <= 0.1 + 1e-6


def test_reflectivity_length_checked():
    caster = make_raycaster("open3d").build([wall(5), wall(8)])
    lidar = Lidar("l", np.eye(4), RosettePattern())
    with pytest.raises(ValueError, match="reflectivity"):
        lidar.scan(caster, np.random.default_rng(0), reflectivity=[0.5])


def test_scan_rig_equals_individual_scans():
    caster = make_raycaster("open3d").build([wall(10.0), wall(-10.0)])
    cfg = lidar_config(model="mid100")
    lidars = [Lidar.from_config("a", np.eye(4), cfg),
              Lidar.from_config("b", pose_matrix(rotation_z(np.pi), [0, 0, 0]), cfg)]
    together = scan_rig(lidars, caster, [lidar_rng(1, i, 3) for i in range(2)])
    alone = [lid.scan(caster, lidar_rng(1, i, 3)) for i, lid in enumerate(lidars)]
    for x, y in zip(together, alone):
        np.testing.assert_array_equal(x.points, y.points)
        np.testing.assert_array_equal(x.ray_time, y.ray_time)
    assert (together[1].points[:, 0] < 0).all()


def test_depth_image_sampling_agrees_with_direct_casting():
    box = (np.array([[4, -1, -1], [6, -1, -1], [6, 1, -1], [4, 1, -1], [4, -1, 1], [6, -1, 1],
                     [6, 1, 1], [4, 1, 1]], np.float32) + [0, 0.5, 0.3],
           np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                     [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]]))
    caster = make_raycaster("open3d").build([box, wall(12.0, normal_tilt_deg=30)])
    lidar = Lidar("l", np.eye(4), RosettePattern(), exact())
    rays, _ = lidar.world_rays(np.random.default_rng(4))
    direct = caster.cast_rays6(rays)
    for interpolation, median_tol in (("nearest", 0.02), ("bilinear", 1e-3)):
        sampled = depth_image_hits(lidar, caster, rays, pixel_deg=0.1,
                                   interpolation=interpolation)
        same = direct.mesh_id == sampled.mesh_id
        assert same.mean() > 0.99
        err = np.abs(direct.t - sampled.t)[same & direct.hit]
        assert np.median(err) < median_tol and np.quantile(err, 0.95) < 0.02
    # the scan built on it: same seed, same rays, returns within a few cm of the direct scan
    scan = scan_depth_image(lidar, caster, np.random.default_rng(4), pixel_deg=0.1)
    ref = lidar.scan(caster, np.random.default_rng(4))
    assert abs(len(scan) - len(ref)) < 0.01 * len(ref)
    with pytest.raises(ValueError, match="interpolation"):
        depth_image_hits(lidar, caster, rays, interpolation="cubic")


def test_configs_compose_as_structured_configs():
    from omegaconf import OmegaConf

    base = OmegaConf.structured(Mid100Config)
    merged = OmegaConf.merge(base, OmegaConf.create({"noise": {"range_sigma_m": 0.03}}))
    cfg = OmegaConf.to_object(merged)
    assert isinstance(cfg, Mid100Config) and isinstance(cfg.noise, LidarNoiseConfig)
    assert make_pattern(cfg).num_rays == 30_000 and cfg.noise.range_sigma_m == 0.03
    bad = OmegaConf.to_object(OmegaConf.merge(base, {"noise": {"max_range_m": 0}}))
    with pytest.raises(ValueError, match=r"noise\.max_range_m"):
        bad.validate()


def test_normal_f32_is_seeded_gaussian():
    from sim.rng import normal_f32

    x = normal_f32(np.random.default_rng(3), 200_001, sigma=0.02)
    assert x.dtype == np.float32 and x.shape == (200_001,) and np.isfinite(x).all()
    z = x / 0.02
    assert abs(z.mean()) < 0.01 and z.std() == pytest.approx(1.0, abs=0.01)
    assert (z ** 4).mean() == pytest.approx(3.0, abs=0.05)          # Gaussian tails
    assert (np.abs(z) < 1).mean() == pytest.approx(0.6827, abs=0.005)
    np.testing.assert_array_equal(x, normal_f32(np.random.default_rng(3), 200_001, sigma=0.02))


def test_scan_rig_equals_individual_scans_for_generated_rays_and_angular_noise():
    # random patterns (rays generated per frame, not sliced from a table) and angular noise take
    # the other branch of world_rays: the shared buffer must give the same rays as separate scans
    caster = make_raycaster("open3d").build([wall(10.0), wall(-10.0)])
    noisy = LidarNoiseConfig(angular_sigma_deg=0.05)
    lidars = [Lidar.from_config("a", np.eye(4), lidar_config(model="random", noise=noisy)),
              Lidar.from_config("b", pose_matrix(rotation_z(np.pi), [0, 0, 0]),
                                lidar_config(model="mid100", noise=noisy))]
    together = scan_rig(lidars, caster, [lidar_rng(2, i, 1) for i in range(2)])
    alone = [lid.scan(caster, lidar_rng(2, i, 1)) for i, lid in enumerate(lidars)]
    for x, y in zip(together, alone):
        assert len(x) > 1000
        np.testing.assert_array_equal(x.points, y.points)
    with pytest.raises(ValueError, match="out"):
        lidars[0].world_rays(lidar_rng(2, 0, 1), out=np.empty((10, 6), np.float32))
