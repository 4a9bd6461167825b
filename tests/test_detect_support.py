"""The point-support check of PointPillars boxes (pipeline.detect.support, `detect.support`): a box
with nothing inside it (a lamp above read as a head) and a thin stem under a wide top (a monitor on
a pole) are dropped; people are kept however the sensor sees them (standing, standing still over
a sequence, sitting, legs hidden behind a table, a sliver at the edge of the field of view, under
a lamp); the detector applies it to its final boxes; settings are validated and reach the
evaluation from params.yaml."""
import numpy as np
import pytest
import torch

from pipeline.detect import DetectorConfig
from pipeline.detect import pointpillars as pp_module
from pipeline.detect.background import sequence_detector
from pipeline.detect.config import SupportConfig
from pipeline.detect.pointpillars import Detections, PointPillarsDetector, build_model
from pipeline.detect.refine import SortedPoints
from pipeline.detect.support import support_features, supported
from pipeline.detect.synthetic import person_surface
from sim.config import ConfigError
from sim.geometry import rotation_z

ON = SupportConfig(enabled=True)
SENSOR = np.array([-6.0, 0.0, 3.0])      # one LiDAR: only the surfaces facing it are seen


def seen(points, normals, rng, density=0.7, sensor=SENSOR):
    """The surface points facing the sensor, thinned, with 1 cm noise."""
    facing = ((sensor - points) * normals).sum(axis=1) > 0
    keep = facing & (rng.random(len(points)) < density)
    return points[keep] + rng.normal(0, 0.01, (keep.sum(), 3))


def person(rng, cx=0.0, cy=0.0, height=1.75, yaw=0.3):
    """A standing person's visible points and true box."""
    local, normals, dims = person_surface(rng, height, n=4000)
    rot = rotation_z(yaw)
    pts = seen(local @ rot.T + [cx, cy, 0.0], normals @ rot.T, rng)
    return pts, np.array([cx, cy, dims[2] / 2, dims[0], dims[1], dims[2], yaw])


def cylinder(rng, n, cx, cy, radius, z0, z1):
    a = rng.uniform(0, 2 * np.pi, n)
    normals = np.c_[np.cos(a), np.sin(a), np.zeros(n)]
    return np.c_[radius * normals[:, :2] + [cx, cy], rng.uniform(z0, z1, n)], normals


def slab(rng, n, centre, size, normal):
    """A flat rectangle facing `normal` (x or y axis)."""
    c, (a, b, h) = np.asarray(centre, float), size
    pts = c + np.c_[rng.uniform(-a / 2, a / 2, n), rng.uniform(-b / 2, b / 2, n), rng.uniform(-h / 2, h / 2, n)]
    return pts, np.tile(normal, (n, 1)).astype(float)


def monitor(rng, cx=0.0, cy=0.0):
    """A 6 cm pole from the floor to 1.55 m holding a 0.55 x 0.4 m screen (the mvor prop), and the
    box the detector puts there."""
    pole = seen(*cylinder(rng, 1500, cx, cy, 0.03, 0.0, 1.55), rng)
    screen = seen(*slab(rng, 3000, [cx - 0.05, cy, 1.75], (0.02, 0.55, 0.4), [-1, 0, 0]), rng)
    return np.r_[pole, screen], np.array([cx, cy, 0.95, 0.22, 0.70, 1.9, 0.0])


def lamp(rng, cx=0.0, cy=0.0):
    """A 0.7 m disc hanging at 2.04-2.16 m, and the box the detector puts under it (a 'head')."""
    a, r = rng.uniform(0, 2 * np.pi, 3000), 0.35 * np.sqrt(rng.random(3000))
    disc = np.c_[cx + r * np.cos(a), cy + r * np.sin(a), rng.choice([2.04, 2.16], 3000)]
    return disc, np.array([cx, cy, 0.75, 0.8, 0.8, 1.5, 0.0])


def check(points, boxes, cfg=ON):
    points = np.asarray(points, np.float64)
    body = points[:, 2] >= 0.15                          # flat floor at z = 0
    sorted_points = SortedPoints.of(points[body], points[body, 2])
    return supported(np.asarray(boxes).reshape(-1, 7), sorted_points, lambda x, y: 0.0, cfg)


def test_prop_boxes_are_dropped_and_people_kept():
    rng = np.random.default_rng(0)
    walker, walker_box = person(rng, 0.0, 0.0)
    pole, pole_box = monitor(rng, 2.0, 1.0)
    disc, disc_box = lamp(rng, 1.0, -2.0)
    keep = check(np.r_[walker, pole, disc], [walker_box, pole_box, disc_box])
    assert keep.tolist() == [True, False, False]
    # what each box shows (the full features; the check itself skips the widths it does not need)
    cloud = np.r_[walker, pole, disc]
    cloud = cloud[cloud[:, 2] >= 0.15]
    feats = support_features(np.array([walker_box, pole_box, disc_box]), SortedPoints.of(cloud, cloud[:, 2]),
                             lambda x, y: 0.0, ON)
    assert feats[0, 0] > 100 and feats[0, 2] > 0.2            # a person: inside, legs wide
    assert feats[1, 2] < 0.1 and feats[1, 4] > 0.4 and feats[1, 3] > feats[1, 1]    # pole under a screen
    assert feats[2, 0] == 0                                    # nothing under the disc
    # off: nothing is judged
    assert check(np.r_[walker, pole, disc], [walker_box, pole_box, disc_box], SupportConfig(enabled=False)).all()


def test_people_kept_however_they_are_seen():
    rng = np.random.default_rng(1)
    for seed in range(10):                  # standing, any heading, height, stride
        r = np.random.default_rng(seed)
        pts, box = person(r, yaw=r.uniform(-np.pi, np.pi), height=r.uniform(1.5, 2.0))
        assert check(pts, [box]).all(), seed
    # legs hidden behind a table (0.9 m): no decision on the legs, the upper body is inside the box
    pts, box = person(rng)
    assert check(pts[pts[:, 2] > 0.95], [box]).all()
    # legs hidden but a 5 cm sliver of one leg seen beside the table: still few points in the band
    # (a thin visible strip of < leg_min_points points makes no decision)
    sliver = pts[(pts[:, 2] < 0.95) & (np.abs(pts[:, 1] - np.median(pts[:, 1])) < 0.025)][:8]
    assert check(np.r_[pts[pts[:, 2] > 0.95], sliver], [box]).all()
    # only a sliver of a lower leg at the edge of the field of view: nothing above it, no stem
    leg = seen(*cylinder(rng, 800, 0.0, 0.0, 0.06, 0.3, 0.6), rng)
    leg = leg[np.abs(leg[:, 1]) < 0.03]
    assert len(leg) >= ON.leg_min_points
    assert check(leg, [[0.0, 0.0, 0.85, 0.4, 0.6, 1.7, 0.0]]).all()
    # a person under the lamp: the lamp above the box does not matter, the person is inside it
    disc, _ = lamp(rng)
    assert check(np.r_[pts, disc], [box]).all()


def test_a_sitting_person_is_kept():
    rng = np.random.default_rng(2)
    parts = [cylinder(rng, 600, 0.45, y, 0.06, 0.0, 0.45) for y in (-0.1, 0.1)]         # shins
    for y in (-0.1, 0.1):                                                                   # thighs
        a, u = rng.uniform(0, 2 * np.pi, 600), rng.uniform(0, 0.45, 600)
        normals = np.c_[np.zeros(600), np.cos(a), np.sin(a)]
        parts.append((np.c_[u, y + 0.07 * np.cos(a), 0.45 + 0.07 * np.sin(a)], normals))
    parts.append(cylinder(rng, 1500, 0.0, 0.0, 0.17, 0.45, 1.05))                           # torso
    head = rng.normal(size=(500, 3))
    head /= np.linalg.norm(head, axis=1, keepdims=True)
    parts.append((head * 0.1 + [0, 0, 1.2], head))
    sensor = np.array([4.0, 1.0, 2.5])                  # seen from the front
    pts = np.concatenate([seen(p, n, rng, sensor=sensor) for p, n in parts])
    box = [0.2, 0.0, 0.65, 0.8, 0.5, 1.3, 0.0]
    feats = support_features(np.array([box]), SortedPoints.of(pts, pts[:, 2]), lambda x, y: 0.0, ON)[0]
    assert feats[2] > 0.3, feats                        # thighs and torso span the band
    assert check(pts, [box]).all()


class FixedBoxes:
    """Stands in for the network's decoding: the same proposals every frame."""

    def __init__(self, boxes):
        self.boxes = np.asarray(boxes, np.float64)

    def __call__(self, heatmap, regression, cfg, grounds):
        return [Detections(self.boxes.copy(), np.linspace(0.9, 0.5, len(self.boxes)))]


def scene(frame, seed=3):
    """Floor + a person standing still (1 mm drift per frame) + the monitor + the lamp, each surface
    resampled every frame."""
    rng = np.random.default_rng([seed, frame])
    floor = np.c_[rng.uniform(-4, 4, 6000), rng.uniform(-4, 4, 6000), rng.normal(0, 0.005, 6000)]
    stander, stander_box = person(np.random.default_rng([seed, 99]), -1.0 + 0.001 * frame, 0.5)
    stander = stander + rng.normal(0, 0.005, stander.shape)
    pole, pole_box = monitor(rng, 2.0, 1.5)
    disc, disc_box = lamp(rng, 1.0, -2.0)
    return np.r_[floor, stander, pole, disc].astype(np.float32), np.array([stander_box, pole_box, disc_box])


def test_the_detector_drops_its_unsupported_boxes_frame_after_frame(monkeypatch):
    cfg = DetectorConfig.from_dict({"x_range": [-4.0, 4.0], "y_range": [-4.0, 4.0], "refine_boxes": False})
    torch.manual_seed(0)
    detector = PointPillarsDetector(build_model(cfg), cfg)
    _, boxes = scene(0)
    monkeypatch.setattr(pp_module, "decode", FixedBoxes(boxes))
    sequence = sequence_detector(detector)               # and the static-background model, on
    assert sequence is not detector
    for k in range(8):                                   # the still person stays, every frame
        points, _ = scene(k)
        found = sequence(points)
        assert len(found) == 1 and np.allclose(found.boxes[0], boxes[0]), k
    detector.cfg = DetectorConfig.from_dict({**cfg.to_dict(), "support": {"enabled": False}})
    assert len(detector(scene(0)[0])) == 3               # off: every proposal comes back


def test_settings_are_validated_with_one_line_errors():
    assert DetectorConfig().support.enabled        # on by default (docs/detection.md, Across rigs)
    for bad, match in (({"min_points": -1}, "detect.support.min_points"),
                       ({"leg_min_points": 2}, "detect.support.leg_min_points"),
                       ({"min_leg_width": 1.5}, "detect.support.min_leg_width"),
                       ({"leg_band": [1.0, 0.3]}, "detect.support.leg_band"),
                       ({"leg_band": "low"}, "detect.support.leg_band"),
                       ({"enabled": "yes"}, "detect.support.enabled"),
                       ({"min_leg_widht": 0.1}, "detect.support.min_leg_widht: unknown key")):
        with pytest.raises(ConfigError, match=match):
            DetectorConfig.from_dict({"support": bad})
    cfg = DetectorConfig.from_dict({"support": {"leg_band": [0.2, 0.9]}})
    assert cfg.support.leg_band == (0.2, 0.9) and cfg.to_dict()["support"]["leg_band"] == [0.2, 0.9]


def test_evaluation_takes_the_params_setting_over_the_checkpoints(tmp_path):
    from pipeline.checkpoints import save_checkpoint_file
    from pipeline.detect.stage import eval_detectors

    saved = DetectorConfig.from_dict({"x_range": [-4.0, 4.0], "y_range": [-4.0, 4.0]})
    values = saved.to_dict()
    del values["support"]                   # a checkpoint written before the option: its default
    ckpt = tmp_path / "pointpillars.pt"
    save_checkpoint_file({"model": build_model(saved).state_dict(), "config": values}, ckpt)
    from pipeline.detect import load_detector
    assert load_detector(ckpt).cfg.support == SupportConfig()
    params = DetectorConfig.from_dict({"support": {"enabled": False, "min_leg_width": 0.1}})
    detector = eval_detectors(params, ckpt, ("pointpillars",))["pointpillars"]
    assert detector.cfg.support == params.support
