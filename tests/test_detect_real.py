"""Real-data check on the bundled Livox BasketBall frame (skipped without ../shared).

The always-run check uses the clustering baseline: a PointPillars model cannot be trained
meaningfully within a unit test's time budget and no checkpoint is committed. The PointPillars
check runs when a model trained on simulated data exists (data/detect/pointpillars.pt from the
detect_train stage, or DETECT_CHECKPOINT=path)."""
from pathlib import Path

import numpy as np
import pytest

from pipeline.crops import points_in_box, person_crops
from pipeline.detect import ClusterDetector, DetectorConfig, estimate_ground, read_cloud

EXAMPLE = Path(__file__).parents[1].parent / "shared" / "licampose_examples" / "BasketBall_example"
pytestmark = pytest.mark.skipif(not EXAMPLE.is_dir(), reason="../shared/licampose_examples is absent")


@pytest.fixture(scope="module")
def scene():
    points, intensity = read_cloud(EXAMPLE / "points_pcd_roi" / "000000.pcd")
    players = [read_cloud(EXAMPLE / "points_ped" / f"000000_{k:03d}.ply")[0] for k in (1, 2, 3)]
    return points, intensity, players


def test_reader_matches_the_documented_frame(scene):
    points, intensity, players = scene
    assert points.shape == (38197, 3) and intensity.shape == (38197,)
    assert [len(p) for p in players] == [397, 327, 241]
    assert estimate_ground(points).z_at(15.0, -8.0) == pytest.approx(-1.235, abs=0.03)


def test_each_annotated_player_is_found(scene):
    points, intensity, players = scene
    # the court's own range (the default range is centred on the simulator's origin)
    cfg = DetectorConfig(x_range=(0.0, 34.0), y_range=(-16.5, 1.0))
    det = ClusterDetector(cfg)(points, intensity)
    assert 3 <= len(det) <= 20
    for k, player in enumerate(players, start=1):
        fractions = [points_in_box(player, box).mean() for box in det.boxes]
        best = int(np.argmax(fractions))
        assert fractions[best] >= 0.8, f"player {k}: best box holds {fractions[best]:.0%} of its points"
        box = det.boxes[best]
        assert 1.4 < box[5] < 2.2, f"player {k}: implausible box height {box[5]:.2f}"
        assert box[2] - box[5] / 2 == pytest.approx(-1.235, abs=0.1), "box stands on the real floor"
    # and the detection -> pose contract: the crop of each player's box holds that player
    crops = person_crops(points, det.boxes, det.scores)
    for player in players:
        centre = (player.min(0) + player.max(0)) / 2
        nearest = min(crops, key=lambda c: np.linalg.norm(c.center[:2] - centre[:2]))
        assert np.linalg.norm(nearest.center - centre) < 0.25


def _trained_checkpoint():
    import os
    path = Path(os.environ.get("DETECT_CHECKPOINT", Path(__file__).parents[1] / "data" / "detect" / "pointpillars.pt"))
    return path if path.is_file() else None


@pytest.mark.skipif(_trained_checkpoint() is None,
                    reason="no trained PointPillars (run the detect_train stage, or set DETECT_CHECKPOINT)")
def test_pointpillars_trained_on_simulation_finds_the_real_players(scene):
    from pipeline.detect import load_detector
    points, intensity, players = scene
    det = load_detector(_trained_checkpoint(), x_range=(0.0, 34.0), y_range=(-16.5, 1.0))(points, intensity)
    for k, player in enumerate(players, start=1):
        best = max(points_in_box(player, box, enlarge=0.1).mean() for box in det.boxes)
        assert best >= 0.8, f"player {k}: best box holds {best:.0%} of its points"
