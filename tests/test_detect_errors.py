"""pipeline.analysis.detect_errors' per-rig rows: the ground row, the inference overrides."""
import numpy as np
import pytest

from pipeline.analysis.detect_errors import ground_errors, load_overrides, main
from pipeline.detect import DetectorConfig
from pipeline.detect.synthetic import SyntheticDataset
from sim.errors import UserError


def _frames(lift: float):
    """Two synthetic frames with the whole scene (floor, people, boxes) moved up by `lift`."""
    out = []
    for i in range(2):
        f = SyntheticDataset(7, 2, court=(8, 5), num_points=30000, num_people=3).frame(i, labels=True)
        points, boxes = f.points.copy(), f.boxes.copy()
        points[:, 2] += lift
        boxes[:, 2] += lift
        out.append((points, f.point_intensity, boxes))
    return out


def test_ground_row_is_the_fitted_floor_under_each_person_minus_its_box_bottom():
    cfg = DetectorConfig(x_range=(-6, 6), y_range=(-4, 4)).validate()
    flat = ground_errors(_frames(0.0), cfg)
    assert flat["persons"] == 6 and flat["ground_abs"] < 0.03 and flat["outside_range"] == 0
    raised = ground_errors(_frames(-1.235), cfg)          # the real BasketBall floor: the same
    assert abs(raised["ground_bias"] - flat["ground_bias"]) < 0.01
    # a floor fitted 0.3 m too high (as walls or clutter could lift it) shows as a +0.3 bias
    frames = [(p, i, b - np.array([0, 0, 0.3, 0, 0, 0, 0])) for p, i, b in _frames(0.0)]
    assert abs(ground_errors(frames, cfg)["ground_bias"] - flat["ground_bias"] - 0.3) < 1e-6
    # true boxes outside the detector's range are counted (never detectable)
    narrow = DetectorConfig(x_range=(-0.5, 0.5), y_range=(-0.5, 0.5)).validate()
    assert ground_errors(_frames(0.0), narrow)["outside_range"] >= 4


def test_overrides_are_nested_yaml_values_and_a_malformed_one_is_one_line():
    assert load_overrides(["refiner.crop_top=0.3", "refiner.views=1", "refine_boxes=false"]) == {
        "refiner": {"crop_top": 0.3, "views": 1}, "refine_boxes": False}
    with pytest.raises(UserError, match="KEY=VALUE"):
        load_overrides(["refiner.crop_top"])


def test_cli_names_a_missing_checkpoint(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--data", str(tmp_path), "--checkpoint", str(tmp_path / "none.pt")])
    assert exit_.value.code == 2 and "none.pt" in capsys.readouterr().err
