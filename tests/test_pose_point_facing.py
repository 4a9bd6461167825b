import math

import numpy as np

from pipeline.pose.point_facing import points_facing_yaw
from sim.geometry import rotation_z


def _person(yaw: float, seed: int = 0, n: int = 300) -> np.ndarray:
    """Points of a stand-in body facing `yaw`: an elliptic trunk wider across the shoulders (0.2 m)
    than deep (0.1 m) from 0.1 to 1.55 m, and a head 6 cm in front of it on top."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 2 * np.pi, n)
    trunk = np.stack([0.1 * np.cos(a), 0.2 * np.sin(a), rng.uniform(0.1, 1.55, n)], 1)  # x forward
    head = rng.normal(0, 0.05, (n // 6, 3)) + [0.06, 0.0, 1.65]
    pts = np.concatenate([trunk, head])
    return pts @ rotation_z(yaw).T + [3.0, -2.0, 0.0]


def _angle(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def test_facing_of_the_points_follows_the_body_in_every_direction():
    for yaw in np.radians([0, 37, 90, 160, -120, -45]):
        got = points_facing_yaw(_person(yaw, seed=int(1000 * yaw) % 97))
        assert _angle(got, yaw) < math.radians(10), (math.degrees(yaw), math.degrees(got))


def test_facing_turns_and_moves_exactly_with_the_world():
    pts = _person(0.3, seed=4)
    yaw = points_facing_yaw(pts)
    c = pts.mean(0)
    for turn in (0.5, 2.0, -2.9):
        turned = (pts - c) @ rotation_z(turn).T + c
        assert _angle(points_facing_yaw(turned), yaw + turn) < 1e-9
    assert _angle(points_facing_yaw(pts + [10.0, 5.0, 1.0]), yaw) < 1e-9
    # row order and non-finite rows do not matter
    shuffled = np.random.default_rng(0).permutation(pts)
    assert _angle(points_facing_yaw(np.concatenate([shuffled, [[np.nan, 0, 0]]])), yaw) < 1e-9


def test_facing_is_unknown_without_enough_of_a_body():
    assert math.isnan(points_facing_yaw(np.zeros((0, 3))))
    assert math.isnan(points_facing_yaw(_person(0.0)[:5]))
    flat = _person(0.0)
    flat[:, 2] = 0.05 * flat[:, 2]                         # a 9 cm high fragment
    assert math.isnan(points_facing_yaw(flat))
    a, z = np.meshgrid(np.linspace(0, 2 * np.pi, 20, endpoint=False), np.linspace(0, 1.8, 20))
    pole = np.stack([0.1 * np.cos(a.ravel()), 0.1 * np.sin(a.ravel()), z.ravel()], 1)   # round
    assert math.isnan(points_facing_yaw(pole))
