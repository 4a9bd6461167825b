import numpy as np

from pipeline.analysis.detect_errors import box_errors, oracle_ap


def _frames(yaw_error_deg=30.0):
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(3):
        gt = np.column_stack([rng.uniform(-5, 5, (4, 2)), np.full(4, 0.85), np.full(4, 0.7),
                              np.full(4, 0.35), np.full(4, 1.7), rng.uniform(-np.pi, np.pi, 4)])
        det = gt.copy()
        det[:, 6] += np.radians(yaw_error_deg)
        frames.append((det, np.linspace(0.9, 0.6, 4), gt))
    return frames


def test_oracle_rows_say_which_field_limits_ap():
    frames = _frames()
    assert oracle_ap(frames)["AP70_3d"] < 50            # 30 deg of yaw on 0.7 x 0.35 m boxes
    assert oracle_ap(frames, [6])["AP70_3d"] == 100.0   # the yaw was the only error
    assert oracle_ap(frames, [3, 4])["AP70_3d"] < 50    # sizes were right already


def test_box_errors_measure_yaw_modulo_pi():
    err = box_errors(_frames(30.0))
    assert err["matched"] == 12 and abs(err["abs_yaw_deg"] - 30.0) < 1e-6 and err["abs_xy"] == 0
    assert abs(box_errors(_frames(170.0))["abs_yaw_deg"] - 10.0) < 1e-6   # a box is pi-periodic


def test_view_counts_say_how_many_views_see_each_detected_joint():
    """pipeline.analysis.views: from the 2D detections alone, the mean views per detected joint
    (what the adapt stage warns on) and the shares seen in two and in three or more views."""
    import dataclasses

    from pipeline.analysis.views import view_counts
    from pipeline.pose.samples import synthetic_sample

    four = [synthetic_sample(3, i, n_views=4, noise_px=0.0) for i in range(2)]
    full = view_counts(four)
    assert full["persons"] == 2 and 3.5 < full["views_per_joint"] <= 4.0 and full["share_three_views"] > 0.9
    det = four[0].det2d.copy()
    det[1:] = np.nan                                  # one view left: no joint in two views
    one = view_counts([dataclasses.replace(four[0], det2d=det)])
    assert one["views_per_joint"] == 1.0 and one["share_two_views"] == 0.0
    assert view_counts([])["persons"] == 0 and view_counts([])["views_per_joint"] == 0.0


def test_views_command_names_a_path_that_is_not_a_dataset(tmp_path, capsys):
    import pytest

    from pipeline.analysis.views import main

    with pytest.raises(SystemExit) as e:
        main(["--params", "params.yaml", str(tmp_path / "missing")])
    assert e.value.code != 0 and f"{tmp_path / 'missing'}: not a simulated dataset" in capsys.readouterr().err


def test_views_command_simulates_and_counts_a_rig_by_name(tmp_path, capsys, monkeypatch):
    """`--rig NAME` counts a rig before it is built: it simulates one sequence of the conf/rig
    option (no images), counts as on a dataset folder, names the result by the rig, and leaves no
    temporary folder; an unknown rig is one line naming --rig."""
    import json
    import tempfile

    import pytest
    import yaml

    from pipeline.analysis.views import main

    params = yaml.safe_load(open("params.yaml"))
    params["pose"]["detector_checkpoint"] = ""          # the clustering baseline: no trained detector
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    out = tmp_path / "views.json"
    main(["--params", str(tmp_path / "params.yaml"), "--rig", "pair", "--frames", "3", "--out", str(out)])
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("--rig pair:")]
    assert line and "rig pair, 2 cameras" in line[0]
    r = json.loads(out.read_text())["--rig pair"]
    assert r["rig"] == "pair" and r["persons"] > 0 and 1.0 < r["views_per_joint"] <= 2.0
    assert not list(scratch.glob("views_*"))             # the simulated sequence is gone
    with pytest.raises(SystemExit) as e:
        main(["--params", str(tmp_path / "params.yaml"), "--rig", "no_such_rig"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code != 0 and len(err) == 1 and err[0].startswith("error: --rig no_such_rig:")
