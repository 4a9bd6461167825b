"""Linking 3D boxes to each view's unordered 2D detections (pipeline.adapt.association) on synthetic
scenes with swapped, missed and false-positive detections."""
import numpy as np
import pytest

from pipeline.adapt.association import AssociationConfig, associate, association_costs
from pipeline.pose.samples import detections_from_joints, synthetic_points, synthetic_skeleton
from sim.geometry import Camera
from sim.skeleton import FLIP15


def scene(seed=0, n=4):
    rng = np.random.default_rng(seed)
    spots = [(-2.0, -1.5), (1.8, -1.2), (-1.0, 2.0), (2.2, 1.9), (0.0, 0.0)][:n]
    joints = [synthetic_skeleton(rng, root_xy=xy) for xy in spots]
    points = [synthetic_points(j, rng, n=200) for j in joints]
    boxes = []
    for j in joints:
        lo, hi = j.min(0) - 0.15, j.max(0) + 0.15
        boxes.append([*(lo + hi) / 2, *(hi - lo), 0.0])
    cams = [Camera.look_at([10 * np.cos(a), 10 * np.sin(a), 3.0], [0, 0, 1], 800, 600, 600.0,
                           dist=[-0.05, 0, 0, 0, 0])
            for a in (0.3, 0.3 + 2 * np.pi / 3, 0.3 + 4 * np.pi / 3)]
    det = np.stack([detections_from_joints(j, cams, rng, noise_px=3.0) for j in joints])   # (P, V, 15, 3)
    return joints, points, np.array(boxes), cams, det, rng


def unordered(det, rng, miss=(), swap=(), false_positives=1):
    """Per view: the persons' detections in random order, minus `miss` (p, v), left/right swapped
    for `swap` (p, v), plus false positives; returns the lists and the truth (v -> {p: index})."""
    P, V = det.shape[:2]
    lists, truth = [], []
    for v in range(V):
        rows, who = [], []
        for p in range(P):
            if (p, v) in miss:
                continue
            d = det[p, v][list(FLIP15)] if (p, v) in swap else det[p, v]
            rows.append(d)
            who.append(p)
        for _ in range(false_positives):
            fp = np.zeros((15, 3))
            fp[:, :2] = rng.uniform([20, 20], [120, 120], (15, 2))   # a person-like blob in a corner
            fp[:, 2] = 0.6
            rows.append(fp)
            who.append(-1)
        order = rng.permutation(len(rows))
        lists.append(np.stack([rows[k] for k in order]))
        truth.append({who[k]: i for i, k in enumerate(order) if who[k] >= 0})
    return lists, truth


@pytest.mark.parametrize("with_points", [True, False])
def test_associate_recovers_identities_despite_swaps_misses_and_false_positives(with_points):
    joints, points, boxes, cams, det, rng = scene()
    lists, truth = unordered(det, rng, miss={(1, 0), (3, 2)}, swap={(0, 1), (2, 2)}, false_positives=2)
    out, link = associate(boxes, points if with_points else None, cams, lists)
    assert out.shape == (4, 3, 15, 3) and link.shape == (4, 3)
    for v in range(3):
        for p in range(4):
            if p in truth[v]:
                assert link[p, v] == truth[v][p], (p, v)
                np.testing.assert_array_equal(out[p, v], lists[v][truth[v][p]])
            else:                       # missed in this view: no detection, and no false positive
                assert link[p, v] == -1, (p, v)
                assert (out[p, v, :, 2] == 0).all() and np.isnan(out[p, v, :, :2]).all()
    assert {i for v in range(3) for i in link[:, v]} .isdisjoint({-2})
    # each false positive stays unlinked
    for v in range(3):
        fps = set(range(len(lists[v]))) - set(truth[v].values())
        assert fps.isdisjoint(set(link[:, v].tolist()))


def test_box_without_detections_and_view_without_detections():
    joints, points, boxes, cams, det, rng = scene(seed=3, n=2)
    lists, _ = unordered(det, rng, false_positives=0)
    lists[1] = np.zeros((0, 15, 3))
    extra = np.array([[30.0, 30.0, 1.0, 0.6, 0.6, 1.8, 0.0]])   # a box nobody detected
    out, link = associate(np.concatenate([boxes, extra]), points + [np.zeros((0, 3))], cams, lists)
    assert (link[:, 1] == -1).all()
    assert (link[2] == -1).all()
    assert (link[:2, [0, 2]] >= 0).all()


def test_costs_are_small_for_the_own_person_and_gate_others():
    joints, points, boxes, cams, det, _ = scene(seed=1, n=3)
    cost = association_costs(boxes, points, cams[0], det[:, 0])
    assert np.all(np.diag(cost) < AssociationConfig().max_cost)
    off = cost[~np.eye(3, dtype=bool)]
    assert np.all(off > np.diag(cost).max())


def test_bad_input():
    _, points, boxes, cams, det, _ = scene(n=2)
    with pytest.raises(ValueError, match="views"):
        associate(boxes, points, cams, [det[:, 0]])
    with pytest.raises(ValueError, match="max_cost"):
        AssociationConfig(max_cost=0)


def test_a_view_linked_to_the_wrong_person_is_relinked_by_the_triangulated_skeleton():
    """Two persons whose anchor costs tie in one view (side by side, crops overlapping): the
    leave-one-out triangulation from the person's other views re-links that view correctly."""
    from pipeline.adapt.association import refine_links

    joints, points, boxes, cams, det, rng = scene(seed=3, n=2)
    views = [det[:, v].copy() for v in range(len(cams))]       # view v: detection p is person p
    link = np.tile(np.arange(2), (len(cams), 1)).T.copy()      # (P, V), all right ...
    link[:, 1] = [1, 0]                                        # ... but view 1 swapped
    det2d = np.stack([np.stack([views[v][link[p, v]] for v in range(len(cams))]) for p in range(2)])
    gates = {v: np.zeros((2, 2)) for v in range(len(cams))}    # every pair admissible
    cfg = AssociationConfig()
    refine_links(boxes, cams, views, det2d, link, gates, cfg)
    assert (link == np.arange(2)[:, None]).all()
    np.testing.assert_array_equal(det2d, det)
    # with refinement off, the swap stays
    link[:, 1] = [1, 0]
    refine_links(boxes, cams, views, det2d, link, gates, AssociationConfig(refine_passes=0))
    assert (link[:, 1] == [1, 0]).all()
    with pytest.raises(ValueError, match="refine_passes"):
        AssociationConfig(refine_passes=-1)


def test_a_consistent_swap_of_two_neighbours_boxes_is_undone_by_their_skeletons():
    """place_by_skeleton: every view links person A's detections to B's box and B's to A's (no
    per-view step can see it); the groups move back to the boxes their skeletons stand in. A right
    assignment, or one that would gain less than the margin, is left alone."""
    from pipeline.adapt.association import place_by_skeleton

    joints, points, boxes, cams, det, rng = scene(n=4)
    link = np.tile(np.arange(4)[:, None], (1, len(cams)))
    same_det, same_link = place_by_skeleton(boxes, cams, det, link)
    assert np.array_equal(same_link, link) and np.array_equal(same_det, det, equal_nan=True)
    swap = [1, 0, 2, 3]
    fixed_det, fixed_link = place_by_skeleton(boxes, cams, det[swap], link[swap])
    assert np.array_equal(fixed_det, det, equal_nan=True) and np.array_equal(fixed_link, link)
    # a box that holds no link can take a group whose skeleton stands in it
    lonely = det.copy()
    lonely[3], lonely[2] = det[2], np.nan
    lonely[2, ..., 2] = 0.0
    lonely_link = link.copy()
    lonely_link[3], lonely_link[2] = link[2], -1
    moved_det, moved_link = place_by_skeleton(boxes, cams, lonely, lonely_link)
    assert np.array_equal(moved_det[2], det[2]) and (moved_link[3] == -1).all()
    # the margin: the swap above gains metres, so a margin larger than that keeps it
    kept, _ = place_by_skeleton(boxes, cams, det[swap], link[swap], margin_m=100.0)
    assert np.array_equal(kept, det[swap], equal_nan=True)
    with pytest.raises(ValueError, match="place_margin_m"):
        AssociationConfig(place_margin_m=-1)


def test_a_point_anchors_one_person_so_two_neighbours_in_line_keep_their_detections():
    """Two persons 0.8 m apart, nearly in line for one of only two cameras, their (enlarged) crops
    overlapping as a detector's boxes of two close persons do: each keeps the shared points nearer
    its own box (owned_points), so the nearer person's points no longer anchor the other box and
    his detection is not linked to it (with shared anchors 9 of these 20 scenes swapped a view;
    two views leave no leave-one-out triangulation to repair it)."""
    from pipeline.adapt.association import owned_points
    from sim.persons import person_crops

    cams = [Camera.look_at([6, 0, 2.2], [0, 0, 0.9], 1280, 720, 800.0),
            Camera.look_at([0, 6, 2.2], [0, 0, 0.9], 1280, 720, 800.0)]
    boxes = np.array([[-0.9, 1.37, 0.9, 0.8, 0.8, 1.75, 0.0], [-0.6, 1.5, 0.9, 0.8, 0.8, 1.75, 0.0]])
    for seed in range(20):
        rng = np.random.default_rng(seed)
        joints = [synthetic_skeleton(rng, root_xy=xy) for xy in [(-1.2, 1.3), (-0.45, 1.55)]]
        crops = person_crops(np.concatenate([synthetic_points(j, rng, n=300) for j in joints]), boxes, enlarge=0.3)
        assert len(crops[0].points) + len(crops[1].points) > 700      # the crops overlap
        own = owned_points(boxes, [c.points for c in crops])
        rows = [{tuple(x) for x in c} for c in (crops[0].points, crops[1].points, *own)]
        assert rows[2].isdisjoint(rows[3]) and rows[2] | rows[3] == rows[0] | rows[1]   # each point once
        det = np.stack([detections_from_joints(j, cams, rng, noise_px=3.0) for j in joints])
        _, link = associate(boxes, [c.points for c in crops], cams, [det[::-1, v] for v in range(2)])
        assert (link == [[1, 1], [0, 0]]).all(), seed
    # one box, or no points: as given
    pts = [np.zeros((3, 3))]
    assert owned_points(boxes[:1], pts) is pts and owned_points(boxes, None) is None
    assert owned_points(boxes, [None, np.zeros((0, 3))])[0] is None
