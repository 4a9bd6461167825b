import numpy as np
import pytest

from pipeline.metrics import mpjpe, pa_mpjpe, pose_report, procrustes_align, rr_mpjpe
from pipeline.pose.samples import synthetic_skeleton
from sim.geometry import rotation_x, rotation_z


def _poses(n=3):
    rng = np.random.default_rng(0)
    return np.stack([synthetic_skeleton(rng) for _ in range(n)])


def test_known_offset_gives_that_mpjpe():
    gt = _poses()
    pred = gt + np.array([0.03, -0.04, 0.0])  # 50 mm everywhere
    assert mpjpe(pred, gt) == pytest.approx(50.0)
    assert rr_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-9)   # a pure shift is root-relative 0
    assert pa_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-6)


def test_rotated_scaled_shifted_copy_has_pa_mpjpe_zero_but_not_mpjpe():
    gt = _poses()
    R = rotation_z(0.7) @ rotation_x(0.3)
    pred = 1.3 * gt @ R.T + np.array([1.0, 2.0, -0.5])
    assert pa_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-6)
    assert mpjpe(pred, gt) > 100
    assert rr_mpjpe(pred, gt) > 10


def test_one_joint_error_per_joint_report():
    gt = _poses(2)
    pred = gt.copy()
    pred[:, 5, 2] += 0.15   # l_wrist 150 mm too high in both poses
    rep = pose_report(pred, gt)
    assert rep["per_joint"]["l_wrist"]["mpjpe"] == pytest.approx(150.0)
    assert rep["per_joint"]["neck"]["mpjpe"] == pytest.approx(0.0)
    assert rep["mpjpe"] == pytest.approx(150.0 / 15)
    assert rep["count"] == 2
    assert rep["pa_mpjpe"] > 0   # an outlier cannot be aligned away


def test_missing_joints_are_left_out_not_zero():
    gt = _poses(1)
    pred = gt + np.array([0.0, 0.0, 0.1])
    gt[0, 3] = np.nan
    assert mpjpe(pred, gt) == pytest.approx(100.0)


def test_procrustes_never_reflects():
    gt = _poses(1)[0]
    mirrored = gt * np.array([-1.0, 1.0, 1.0])
    aligned = procrustes_align(mirrored, gt)
    R_fit = np.linalg.lstsq(mirrored - mirrored.mean(0), aligned - aligned.mean(0), rcond=None)[0]
    assert np.linalg.det(R_fit) > 0


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="pred/gt"):
        mpjpe(np.zeros((2, 15, 3)), np.zeros((2, 14, 3)))


def test_an_undefined_figure_is_null_in_the_metrics_files_and_named_on_the_console():
    """DLT with no joint seen in two views scores NaN; the metrics files are strict JSON (null, not
    NaN, which jq and JavaScript refuse) and the console says 'not defined'."""
    import json

    from pipeline.metrics import mm_text
    from sim.atomic import json_text

    gt = _poses(2)
    dlt = np.full_like(gt, np.nan)                   # nothing triangulated
    rep = pose_report(dlt, gt)
    doc = {"dlt": {k: rep[k] for k in ("mpjpe", "pa_mpjpe")}, "rows": [1.5, float("inf")], "n": 2}
    text = json_text(doc)

    def refuse(constant):
        raise ValueError(constant)

    back = json.loads(text, parse_constant=refuse)   # strict: no NaN / Infinity tokens
    assert back == {"dlt": {"mpjpe": None, "pa_mpjpe": None}, "rows": [1.5, None], "n": 2}
    assert text.endswith("}\n") and json_text({"a": 1.25}) == json.dumps({"a": 1.25}, indent=2) + "\n"
    assert mm_text(rep["mpjpe"]) == "not defined" and mm_text(None) == "not defined"
    assert mm_text(12.34) == "12.3 mm"


def test_the_dlt_row_says_how_many_joints_it_placed(tmp_path):
    """DLT is scored on the joints it triangulates: the pose and adapt stages write the share
    (triangulated_fraction, one helper) and their console lines name it only when below 1."""
    import json

    from pipeline.metrics import figures_line, triangulated_fraction
    from sim.atomic import write_json_atomic

    gt = _poses(2)
    dlt = gt.copy()
    dlt[0, :5] = np.nan                                # 5 of 30 joints seen in fewer than two views
    frac = triangulated_fraction(dlt)
    assert frac == round(25 / 30, 4)
    row = {"mpjpe": mpjpe(dlt, gt), "pa_mpjpe": float("nan"), "triangulated_fraction": frac}
    line = figures_line("dlt", row)
    assert line == "dlt: MPJPE 0.0 mm, PA-MPJPE not defined (83 % of the joints triangulated)"
    assert figures_line("fused", {"mpjpe": 30.04, "pa_mpjpe": 20.0, "rr_mpjpe": 25.0}) == \
        "fused: MPJPE 30.0 mm, PA-MPJPE 20.0 mm, root-relative 25.0 mm"
    assert triangulated_fraction(gt) == 1.0 and "triangulated" not in figures_line("dlt", {**row, "triangulated_fraction": 1.0})
    out = tmp_path / "m" / "dlt.json"
    write_json_atomic(out, {"dlt": row})             # the writer of every metrics file: strict JSON
    assert json.loads(out.read_text()) == {"dlt": {**row, "pa_mpjpe": None}}
    assert out.read_text().endswith("}\n") and not list(out.parent.glob("*.tmp"))
