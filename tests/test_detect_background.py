"""The static-background model (pipeline.detect.background): a wall that stays put is removed after
a few frames while a walking person and one standing still are kept; one frame removes nothing;
deterministic; bad settings give one-line errors; and `python -m pipeline.detect.rigs`."""
import json

import numpy as np
import pytest
import yaml

from pipeline.detect import ClusterDetector, DetectorConfig
from pipeline.detect.background import SequenceDetector, sequence_detector
from pipeline.detect.config import BackgroundConfig
from pipeline.detect.pointpillars import Detections
from pipeline.detect.synthetic import SyntheticDataset
from sim.config import ConfigError

RANGE = {"x_range": [-6.0, 6.0], "y_range": [-4.0, 4.0]}
ON = BackgroundConfig(enabled=True)


class Recorder:
    """A stand-in detector that keeps the points it was given."""

    def __init__(self, cfg=None):
        self.cfg = cfg or DetectorConfig.from_dict(RANGE)
        self.seen = []

    def __call__(self, points, intensity=None, ground=None):
        self.seen.append(np.asarray(points).copy())
        return Detections(np.zeros((0, 7)), np.zeros(0))


def scene(frame: int, seed: int = 0):
    """Floor + a 4 m wall + a person walking 0.15 m per frame + a person standing still; each
    surface resampled every frame (a non-repeating scan pattern). Returns points and a label per
    point: 0 floor, 1 wall, 2 walker, 3 stander."""
    rng = np.random.default_rng([seed, frame])
    floor = np.c_[rng.uniform(-5, 5, 3000), rng.uniform(-3.5, 3.5, 3000), rng.normal(0, 0.01, 3000)]
    wall = np.c_[rng.uniform(-2, 2, 1500), np.full(1500, 3.0) + rng.normal(0, 0.01, 1500), rng.uniform(0, 2.5, 1500)]

    def person(cx, cy, n=400):
        a = rng.uniform(0, 2 * np.pi, n)
        return np.c_[cx + 0.2 * np.cos(a), cy + 0.15 * np.sin(a), rng.uniform(0.0, 1.75, n)]

    walker = person(-4.0 + 0.15 * frame, -1.0)
    stander = person(2.0, 0.5)
    points = np.concatenate([floor, wall, walker, stander]).astype(np.float32)
    labels = np.repeat([0, 1, 2, 3], [len(floor), len(wall), len(walker), len(stander)])
    return points, labels


def test_static_wall_removed_walking_and_standing_people_kept():
    rec = Recorder()
    det = sequence_detector(rec, ON)
    assert isinstance(det, SequenceDetector)
    removed = []
    for k in range(10):
        points, labels = scene(k)
        before = len(rec.seen)
        det(points)
        assert len(rec.seen) == before + 1
        kept = rec.seen[-1]
        # which labels survived: match the kept rows back to the input rows
        survived = np.isin(points.view([("", points.dtype)] * 3).ravel(), kept.view([("", kept.dtype)] * 3).ravel())
        removed.append({lab: 1 - survived[labels == lab].mean() for lab in range(4)})
    for k in range(ON.min_frames):                     # no history yet: nothing removed
        assert all(v == 0 for v in removed[k].values())
    for k in range(ON.min_frames + 2, 10):            # then the wall goes, the people stay
        assert removed[k][1] > 0.8, removed[k]
        assert removed[k][2] == 0 and removed[k][3] == 0, removed[k]
        assert removed[k][0] == 0                       # the floor is never removed
    assert det.last_removed > 1000


def test_without_the_extent_rule_a_person_standing_still_is_removed_too():
    # what min_extent protects: occupancy alone cannot tell a still person from a prop
    rec = Recorder()
    det = sequence_detector(rec, BackgroundConfig(enabled=True, min_extent=0.0))
    for k in range(8):
        points, labels = scene(k)
        det(points)
    assert len(rec.seen[-1]) < len(points) - 1500 - 200


def test_single_frame_and_disabled_model_change_nothing():
    ds = SyntheticDataset(3, 4, court=(8, 5), num_points=8000, num_people=3)
    cluster = ClusterDetector(DetectorConfig.from_dict(RANGE))
    assert sequence_detector(cluster, BackgroundConfig(enabled=False)) is cluster      # off: no wrapper
    off = ClusterDetector(DetectorConfig.from_dict({**RANGE, "background": {"enabled": False}}))
    assert sequence_detector(off) is off                               # the detector's own setting
    assert isinstance(sequence_detector(cluster), SequenceDetector)    # the default: on
    frame = ds.frame(0)
    wrapped = sequence_detector(cluster, ON)
    a, b = wrapped(frame.points), cluster(frame.points)
    assert wrapped.last_removed == 0
    np.testing.assert_array_equal(a.boxes, b.boxes)
    np.testing.assert_array_equal(a.scores, b.scores)
    # a stand-in without settings passes through untouched
    plain = lambda points, intensity=None: None       # noqa: E731
    assert sequence_detector(plain) is plain
    # wrapping a wrapper starts a new sequence instead of filtering twice
    again = sequence_detector(wrapped)
    assert isinstance(again, SequenceDetector) and again.detector is cluster and len(again.model.history) == 0


def test_deterministic_and_reset():
    def run(det):
        out = []
        for k in range(7):
            det(scene(k)[0])
            out.append(det.detector.seen[-1])
        return out

    first = sequence_detector(Recorder(), ON)
    a, b = run(first), run(sequence_detector(Recorder(), ON))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    first.reset()
    first.detector.seen.clear()
    for x, y in zip(run(first), a):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("section, match", [
    ({"min_fraction": 1.5}, "detect.background.min_fraction: must be in"),
    ({"window": 0}, "detect.background.window"),
    ({"window": "ten"}, "detect.background.window: must be an integer"),
    ({"min_frames": 30}, "detect.background.min_frames"),
    ({"voxel_size": 0.0}, "detect.background.voxel_size"),
    ({"enabled": "yes"}, "detect.background.enabled: must be true or false"),
    ({"min_extent": -1}, "detect.background.min_extent"),
    ({"windw": 5}, "detect.background.windw: unknown key"),
])
def test_bad_settings_one_line(section, match, tmp_path):
    with pytest.raises(ConfigError, match=match) as err:
        DetectorConfig.from_dict({"background": section})
    assert "\n" not in str(err.value)
    from pipeline.detect.stage import load_params
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"detect": {"background": section}}))
    with pytest.raises(ConfigError, match=match):
        load_params(params)


def test_rigs_command_scores_each_rig_with_and_without_background(tmp_path, capsys):
    from pipeline.detect.rigs import main, run_rigs
    cfg = DetectorConfig.from_dict({**RANGE, "cluster": {"min_points": 10}})
    out = run_rigs(cfg, {"a": tmp_path, "b": tmp_path}, None, tmp_path / "m.json", methods=("cluster",),
                   dataset_factory=lambda p: SyntheticDataset(5, 4, court=(8, 5), num_points=8000, num_people=3))
    saved = json.loads((tmp_path / "m.json").read_text())
    assert saved == out and set(out) == {"a", "b", "mean"}
    assert set(out["a"]) == {"cluster", "cluster+background", "num_frames"}
    assert set(out["a"]["cluster"]) == {"AP50_3d", "AP70_3d", "MOTA"}
    assert out["mean"]["cluster"]["AP50_3d"] == out["a"]["cluster"]["AP50_3d"] > 0
    # a missing rig split: one line, exit 2
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"detect": {}, "detect_rig_splits": {"nowhere": {"seed": 1, "frames": 2}}}))
    with pytest.raises(SystemExit) as code:
        main(["--params", str(params), "--data-root", str(tmp_path / "none"), "--out", str(tmp_path / "o.json")])
    assert code.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rig split not found" in err[0]
