"""Static clutter (sim/clutter.py): a seeded scene option of any rig (rig.clutter)."""
import numpy as np
import pytest

from sim.clutter import CLUTTER_KINDS, ClutterConfig, build_clutter
from sim.config import ConfigError, RigConfig, build_dataclass
from sim.rigs import scene_config_from_rig
from sim.scene import SceneConfig, build_props

BOUNDS = dict(xmin=-4.0, xmax=4.0, ymin=-3.0, ymax=3.0)


def _clutter_props(cfg, seed):
    return [p for p in build_props(cfg, seed) if p.name.startswith("clutter_")]


def test_off_by_default_leaves_the_props_unchanged():
    plain = SceneConfig(props=["hoop", "benches"], **BOUNDS)
    assert plain.clutter.count == 0
    names = [p.name for p in build_props(plain, seed=3)]
    assert names == [p.name for p in build_props(SceneConfig(props=["hoop", "benches"], **BOUNDS))]
    assert not any(n.startswith("clutter_") for n in names)


def test_seeded_outside_the_walking_area_and_clear_of_the_nodes():
    nodes = [[-6.0, 0.0], [5.5, 2.0]]
    cfg = SceneConfig(props=[], clutter={"count": 20, "band": [0.2, 3.0], "clear_radius": 1.0},
                      clear_xy=nodes, **BOUNDS)
    first = _clutter_props(cfg, seed=11)
    again = _clutter_props(cfg, seed=11)
    other = _clutter_props(cfg, seed=12)
    assert len(first) >= 15                                  # a few may find no free place
    assert [p.name for p in first] == [p.name for p in again]
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(first, again))
    assert not all(len(a.vertices) == len(b.vertices) and np.allclose(a.vertices, b.vertices)
                   for a, b in zip(first, other))
    kinds = {p.name.split("_", 2)[2] for p in first}
    assert kinds <= set(CLUTTER_KINDS) and len(kinds) >= 4
    for p in first:
        lo, hi = p.vertices.min(0), p.vertices.max(0)
        assert p.vertices.dtype == np.float32 and p.faces.dtype == np.int32
        assert lo[2] == pytest.approx(0.0, abs=1e-4) and hi[2] > 0.4      # stands on the floor
        # no part inside the bounds people walk in
        inside = lo[0] < 4.0 and hi[0] > -4.0 and lo[1] < 3.0 and hi[1] > -3.0
        assert not inside, p.name
        for cx, cy in nodes:
            gap = np.hypot(max(lo[0] - cx, 0, cx - hi[0]), max(lo[1] - cy, 0, cy - hi[1]))
            assert gap >= 1.0 - 1e-6, p.name
        # within the band (plus the object's own size)
        assert lo[0] > -4.0 - 3.0 - 4.5 and hi[0] < 4.0 + 3.0 + 4.5


def test_kinds_and_seed_offset():
    cfg = SceneConfig(props=[], clutter={"count": 6, "kinds": ["pole"]}, **BOUNDS)
    poles = _clutter_props(cfg, seed=1)
    assert poles and all(p.name.endswith("_pole") for p in poles)
    moved = SceneConfig(props=[], clutter={"count": 6, "kinds": ["pole"], "seed_offset": 1}, **BOUNDS)
    assert not np.allclose(poles[0].vertices.mean(0), _clutter_props(moved, seed=1)[0].vertices.mean(0))


def test_rig_key_is_validated_and_reaches_the_scene():
    rig = build_dataclass(RigConfig, {"name": "r", "bounds": [-4, 4, -3, 3], "num_people": 2,
                                      "nodes": [{"name": "n0", "position": [-6, 0, 2], "target": [0, 0, 1]}],
                                      "clutter": {"count": 5}}, "rig")
    scene = scene_config_from_rig(rig, 10.0, 3)
    assert scene.clutter.count == 5 and scene.clear_xy == [[-6.0, 0.0]]
    for bad, key in (({"count": -1}, "rig.clutter.count"), ({"kinds": ["sofa"]}, "rig.clutter.kinds"),
                     ({"band": [3.0, 1.0]}, "rig.clutter.band"), ({"colour": 1}, "rig.clutter.colour")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            build_dataclass(RigConfig, {"name": "r", "bounds": [-4, 4, -3, 3], "num_people": 2,
                                        "nodes": [{"name": "n0", "position": [-6, 0, 2], "target": [0, 0, 1]}],
                                        "clutter": bad}, "rig")


def test_no_room_means_fewer_objects_not_misplaced_ones():
    # every spot of a thin band lies within clear_radius of a node: nothing is placed
    cfg = ClutterConfig(count=4, band=[0.0, 0.1], clear_radius=10.0).validate()
    assert build_clutter(cfg, (-1, 1, -1, 1), seed=0, clear_xy=[[0.0, 0.0]]) == []
