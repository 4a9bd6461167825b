"""The one PersonSample builder (sim.persons.build_person_samples) and the layering it enables."""
import ast
from pathlib import Path

import numpy as np
import pytest

from pipeline.pose.samples import samples_from_frame, synthetic_sample
from sim.persons import build_person_samples, cube_center


def _frame_data():
    a, b = synthetic_sample(seed=2, index=0), synthetic_sample(seed=2, index=1)
    cams = a.cameras
    det = np.stack([a.det2d, b.det2d])
    pts = np.concatenate([a.points, b.points + [30.0, 0, 0]])
    boxes = np.array([[*cube_center(a.points), 1.0, 1.0, 2.2, 0.3],
                      [*cube_center(b.points + [30.0, 0, 0]), 1.0, 1.0, 2.2, 0.0]])
    return a, b, cams, det, pts, boxes


def test_boxes_person_clouds_and_placement_fallback():
    a, b, cams, det, pts, boxes = _frame_data()
    # ground-truth or detector boxes crop the scene cloud; the cube sits at the crop's point box
    s, notes = build_person_samples(cams, det, points=pts, boxes=boxes, joints15=np.stack([a.joints15, b.joints15]),
                                    person_ids=[7, 9], frame_index=4)
    assert [x.person_id for x in s] == [7, 9] and s[0].frame_index == 4 and notes == ["", ""]
    assert len(s[0].points) == len(a.points) and np.allclose(s[0].center, cube_center(a.points))
    assert np.array_equal(s[1].joints15, b.joints15) and np.allclose(s[0].meta["box"], boxes[0])
    # per-person clouds win over boxes; a box without points falls back to its centre
    s, notes = build_person_samples(cams, det, person_points=[a.points, np.zeros((0, 3))], boxes=boxes)
    assert np.allclose(s[0].center, cube_center(a.points)) and np.allclose(s[1].center, boxes[1, :3])
    assert notes[1] == "no LiDAR points: camera evidence only"
    # neither points nor box: `place` decides, None when it cannot
    s, notes = build_person_samples(cams, det, place=lambda p: np.zeros(3) if p == 0 else None)
    assert np.allclose(s[0].center, 0) and "triangulated" in notes[0]
    assert s[1] is None and notes[1].startswith("cannot place")
    with pytest.raises(ValueError, match="boxes"):
        build_person_samples(cams, det, points=pts, boxes=boxes[:1])
    with pytest.raises(ValueError, match="det2d"):
        build_person_samples(cams, det[:, :2], points=pts, boxes=boxes)


def test_box_jitter_is_seeded_and_frames_use_the_builder():
    a, b, cams, det, pts, boxes = _frame_data()

    class Frame:
        index, cameras, points, det2d = 3, cams, pts, det
        person_ids = np.array([5, 6])
        joints15 = np.stack([a.joints15, b.joints15])

    Frame.boxes = boxes
    one = samples_from_frame(Frame, box_jitter=0.1, rng=np.random.default_rng(1))
    two = samples_from_frame(Frame, box_jitter=0.1, rng=np.random.default_rng(1))
    assert all(np.array_equal(x.center, y.center) for x, y in zip(one, two))
    only = samples_from_frame(Frame, boxes=boxes[1:], persons=[1])
    assert len(only) == 1 and only[0].person_id == 6 and np.array_equal(only[0].det2d, det[1])


def test_a_frame_without_cameras_gives_samples_with_no_views_and_dlt_places_nothing():
    """A LiDAR-only rig (no camera): samples have a cloud and zero views, and DLT returns NaN
    joints (counted as not triangulated) instead of a traceback from np.stack / reshape."""
    from pipeline.baselines.dlt import triangulate_joints

    a, b, cams, det, pts, boxes = _frame_data()

    class Frame:
        index, cameras, points, det2d = 0, [], pts, np.zeros((2, 0, 15, 3))
        person_ids = np.array([5, 6])
        joints15 = np.stack([a.joints15, b.joints15])

    Frame.boxes = boxes
    samples = samples_from_frame(Frame)
    assert len(samples) == 2 and all(s.det2d.shape == (0, 15, 3) and len(s.points) for s in samples)
    assert np.isnan(triangulate_joints([], samples[0].det2d)).all()
    assert np.isnan(triangulate_joints(cams[:1], det[0][:1])).all()       # one view: nothing either


def test_sim_never_imports_pipeline():
    root = Path(__file__).resolve().parents[1] / "sim"
    offenders = []
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.name}: {n}" for n in names if n == "pipeline" or n.startswith("pipeline.")]
    assert not offenders, offenders
