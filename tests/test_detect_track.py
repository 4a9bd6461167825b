"""Tracking on synthetic sequences whose true identities are known."""
import numpy as np
import pytest

from pipeline.detect.track import Tracker, TrackerConfig, track_sequence, tracking_metrics

DT = 0.1


def boxes_at(positions):
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    return np.c_[positions, np.full(len(positions), 0.9), np.tile([0.3, 0.5, 1.8, 0.0], (len(positions), 1))]


def walkers(num_frames, starts, velocities):
    starts, velocities = np.asarray(starts, float), np.asarray(velocities, float)
    return [starts + velocities * t * DT for t in range(num_frames)]


def run(frames_positions, cfg=None, drop=None):
    dets = []
    for t, pos in enumerate(frames_positions):
        keep = np.ones(len(pos), dtype=bool) if drop is None else drop(t, len(pos))
        dets.append((boxes_at(pos[keep]), np.ones(keep.sum())))
    return track_sequence(dets, cfg or TrackerConfig(min_hits=1), dt=DT)


def gt_frames(frames_positions):
    return [(pos, np.arange(len(pos))) for pos in frames_positions]


def test_straight_walkers_keep_their_ids():
    seq = walkers(30, [[0, 0], [0, 3], [5, 1]], [[1.4, 0], [1.2, 0.2], [-1.0, 0.5]])
    tracks = run(seq)
    ids = np.array([t[1] for t in tracks])
    assert ids.shape == (30, 3)
    assert (ids == ids[0]).all(), "each walker keeps one id for the whole sequence"
    m = tracking_metrics(gt_frames(seq), tracks)
    assert m.id_switches == 0 and m.mota == pytest.approx(1.0) and m.idf1 == pytest.approx(1.0)


def test_crossing_paths_resolved_by_constant_velocity():
    # two people walk towards each other along nearly the same line (0.1 m apart) at 0.2 m per
    # frame; at frame 20 they stand at x = 3.9 and 4.1, at frame 21 at 4.1 and 3.9: matching on
    # the last positions alone would swap them (0.1 m < 0.2 m), the constant-velocity prediction does not
    seq = walkers(40, [[-0.1, 0], [8.1, 0.1]], [[2.0, 0], [-2.0, 0]])
    naive = np.linalg.norm(seq[20][:, None] - seq[21][None], axis=2)
    assert naive[0, 1] < naive[0, 0]
    cfg = TrackerConfig(min_hits=1, gate=0.6)
    tracks = run(seq, cfg)
    m = tracking_metrics(gt_frames(seq), tracks)
    assert m.id_switches == 0
    assert m.idf1 == pytest.approx(1.0)
    # the first walker's id ends up at the right-hand side
    first_id = tracks[0][1][np.argmin(tracks[0][0][:, 0])]
    final_boxes, final_ids = tracks[-1]
    assert final_boxes[list(final_ids).index(first_id), 0] > 7.0


def test_coasting_through_missed_detections_and_track_death():
    seq = walkers(20, [[0, 0]], [[1.5, 0]])
    # missed in frames 8 and 9: the track coasts on its velocity and is re-found with the same id
    tracks = run(seq, TrackerConfig(min_hits=1, max_misses=3),
                 drop=lambda t, n: np.full(n, t not in (8, 9)))
    ids = [int(i) for _, ids in tracks for i in ids]
    assert set(ids) == {ids[0]}
    m = tracking_metrics(gt_frames(seq), tracks)
    assert m.misses == 2 and m.id_switches == 0

    tracker = Tracker(TrackerConfig(min_hits=1, max_misses=1))
    tracker.update(boxes_at([[0, 0]]))
    for _ in range(3):
        tracker.update(np.zeros((0, 7)))
    assert tracker.tracks == []          # dead after max_misses + 1 empty frames
    _, new_ids = tracker.update(boxes_at([[0, 0]]))
    assert new_ids.tolist() == [1]       # a new person gets a new id


def test_birth_needs_min_hits():
    tracker = Tracker(TrackerConfig(min_hits=3))
    outs = [tracker.update(boxes_at([[0.1 * t, 0]]))[1].tolist() for t in range(4)]
    assert outs == [[], [], [0], [0]]


def test_metrics_count_switches_false_positives_and_misses():
    gt = [(np.array([[0, 0], [5, 0]]), np.array([0, 1]))] * 4
    # tracker swaps the two ids at frame 2, and adds a false positive in frame 3
    pred = [(np.array([[0, 0], [5, 0]]), np.array([10, 11])),
            (np.array([[0, 0], [5, 0]]), np.array([10, 11])),
            (np.array([[0, 0], [5, 0]]), np.array([11, 10])),
            (np.array([[0, 0], [5, 0], [9, 9]]), np.array([11, 10, 12]))]
    m = tracking_metrics(gt, pred)
    assert m.id_switches == 2 and m.false_positives == 1 and m.misses == 0
    assert m.mota == pytest.approx(1 - 3 / 8)
    # best global assignment: 0<->10, 1<->11 in 2 frames each (or the swap, also 2 each): IDTP = 4
    assert m.idf1 == pytest.approx(2 * 4 / (8 + 9))


def test_bad_tracker_settings():
    with pytest.raises(ValueError, match="track.gate"):
        TrackerConfig(gate=0).validate()
    with pytest.raises(ValueError, match="dt"):
        Tracker().update(boxes_at([[0, 0]]), dt=0)
