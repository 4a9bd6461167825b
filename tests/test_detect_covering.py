"""pipeline.detect.covering / rig_area: a detector searches the whole capture area of any rig, also
one whose area lies off the grid it was trained on (an imported calibration's world frame)."""
import numpy as np

from pipeline.detect import ClusterDetector, DetectorConfig, covering, rig_area
from pipeline.detect.background import SequenceDetector, sequence_detector
from pipeline.detect.synthetic import synthetic_frame
from tests.simdata import tiny_dataset  # noqa: F401  (fixture)


def test_a_covered_area_keeps_the_detector_and_another_widens_a_copy():
    det = ClusterDetector(DetectorConfig())        # x [-18, 18], y [-9.6, 9.6]
    assert covering(det, ((-10.0, -5.0), (10.0, 5.0))) is det
    assert covering(det, None) is det
    wide = covering(det, ((1.0, -17.0), (33.0, -1.0)))
    assert wide is not det and det.cfg.x_range == (-18.0, 18.0)          # the original untouched
    assert wide.cfg.x_range[0] == -18.0 and wide.cfg.x_range[1] > 33.0
    assert wide.cfg.y_range[0] == -17.0 and wide.cfg.y_range[1] == 9.6
    seq = covering(sequence_detector(det), ((1.0, -17.0), (33.0, -1.0)))
    assert isinstance(seq, SequenceDetector) and seq.cfg.y_range == wide.cfg.y_range


def test_persons_off_the_trained_grid_are_found_once_the_grid_covers_them():
    frame = synthetic_frame(3, 0, court=(8, 5), num_points=6000, num_people=3)
    shift = np.array([26.0, -12.0, 0.0])           # the area now at x 22..30, y -14.5..-9.5
    points = np.asarray(frame.points, np.float32) + shift.astype(np.float32)
    det = ClusterDetector(DetectorConfig())
    inside = det(np.asarray(frame.points, np.float32)).boxes
    assert len(inside) == 3
    area = ((22.0 - 1, -14.5 - 1), (30.0 + 1, -9.5 + 1))
    found = covering(det, area)(points).boxes
    assert len(found) == 3
    np.testing.assert_allclose(np.sort(found[:, 0]), np.sort(inside[:, 0] + shift[0]), atol=1e-3)
    assert len(det(points).boxes) < 3                 # the trained grid alone misses them


def test_rig_area_is_the_rigs_bounds_widened_and_none_without_a_meta(tiny_dataset):  # noqa: F811
    from sim.dataset import SimDataset

    ds = SimDataset(tiny_dataset)
    xmin, xmax, ymin, ymax = ds.meta["config"]["rig"]["bounds"]
    assert rig_area(ds) == ((xmin - 1.0, ymin - 1.0), (xmax + 1.0, ymax + 1.0))
    assert rig_area(ds, margin=0.0) == ((xmin, ymin), (xmax, ymax))
    assert rig_area(object()) is None

