"""The report stage: its tables hold the numbers of the metrics files, the HTML is self-contained,
absent inputs give notes, bad input gives one line, and the output is reproducible."""
import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.pose.volume import CubeConfig
from pipeline.report.study import main
from tests.simdata import tiny_dataset  # noqa: F401  (fixture)

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO.parent / "shared" / "licampose_examples"
JOINTS = ("neck", "nose", "mid_hip")


def _pose(base: float) -> dict:
    """A pose.json-layout file: fused, camera_only, lidar_only, dlt."""
    return {m: {"mpjpe": base + k + 0.04, "pa_mpjpe": base + k - 0.26, "rr_mpjpe": base, "count": 37}
            for k, m in enumerate(("fused", "lidar_only", "camera_only", "dlt"))} | {
        "config": {"model": "fast", "grid": 32, "epochs": 3, "test_persons": 37}}


def _write_csv(path: Path, header, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _entropy_rows(rho):
    return {"spearman_max_entropy_vs_mpjpe": rho, "persons": 3,
            "by_lambda": [{"lambda": lam, "threshold_nats": round(lam * 10.4 / 12.48, 3), "kept_fraction": f,
                           "kept_mpjpe": e} for lam, f, e in ((4.0, 0.0, None), (6.0, 0.5, 61.23), (12.48, 1.0, 70.0))]}


def write_fixture(root: Path, ablation=True, random_rigs=True):
    m = root / "metrics"
    m.mkdir(parents=True, exist_ok=True)
    (m / "detect.json").write_text(json.dumps({
        "pointpillars": {"AP50_3d": 91.234, "AP70_3d": 55.678, "AP50_bev": 92.0, "AP70_bev": 60.0, "MOTA": 88.0,
                         "IDF1": 90.0}, "num_frames": 4}))
    _write_csv(m / "detect_pr.csv", ("method", "iou", "mode", "recall", "precision"),
               [("pointpillars", iou, mode, r, 1 - r / 2) for iou in ("0.50", "0.70") for mode in ("3d", "bev")
                for r in (0.1, 0.5, 0.9)])
    (m / "pose.json").write_text(json.dumps(_pose(41.0)))
    (m / "pose_panoptic.json").write_text(json.dumps(_pose(23.0)))
    for name in ("pose_per_joint.csv", "pose_panoptic_per_joint.csv"):
        _write_csv(m / name, ("method", "joint", "mpjpe", "pa_mpjpe", "rr_mpjpe"),
                   [(meth, j, 30 + k, 20, 25) for meth in ("fused", "dlt") for k, j in enumerate(JOINTS)])
    rows = {"dlt": {"mpjpe": 56.71, "pa_mpjpe": 52.2}, "direct": {"mpjpe": 158.77, "pa_mpjpe": 150.0, "mean_max_entropy": 7.2},
            "adapted": {"mpjpe": 33.33, "pa_mpjpe": 30.0, "mean_max_entropy": 3.1},
            "oracle": {"mpjpe": 30.01, "pa_mpjpe": 28.0, "mean_max_entropy": 2.0}}
    cam = {k: dict(v, mpjpe=v["mpjpe"] + 5) for k, v in rows.items()}
    cam["dlt"] = rows["dlt"]
    gt = {k: {"mpjpe": v["mpjpe"] - 2, "pa_mpjpe": v["pa_mpjpe"] - 1} for k, v in rows.items()}
    gt["dlt"] = rows["dlt"]
    (m / "adapt.json").write_text(json.dumps({"target": rows, "variants": {"fused": rows, "camera_only": cam},
                                              "gt_boxes": {"target": gt, "variants": {"fused": gt, "camera_only": gt}},
                                              "config": {"test_persons": 3, "epochs": 2, "terms": ["2d"],
                                                         "views_per_joint": 2.46}}))
    (m / "adapt_entropy.json").write_text(json.dumps({
        v: {"direct": _entropy_rows(0.5612), "adapted": _entropy_rows(0.1234),
            "epochs": [{"epoch": e, "kept_pseudo_labels": 2 * e, "persons": 4, "mean_max_entropy": 4.0 - e,
                        "test_mpjpe": 90.0 - 10 * e} for e in range(3)]} for v in ("fused", "camera_only")}))
    _write_csv(m / "adapt_persons.csv", ("variant", "model", "person", "max_entropy", "mpjpe"),
               [(v, mod, p, 3 + p, 50 + 10 * p) for v in ("fused", "camera_only") for mod in ("direct", "adapted")
                for p in range(3)])
    if ablation:   # ordering differs from the paper's: 2D + prior is best here
        (m / "adapt_ablation.json").write_text(json.dumps({
            "2d": {"mpjpe": 90.12, "pa_mpjpe": 80.0, "selected_epoch": 3, "selected_alpha": 0.75},
            "2d_3d": {"mpjpe": 85.0, "pa_mpjpe": 79.0},
            "2d_prior": {"mpjpe": 70.0, "pa_mpjpe": 60.0}, "all": {"mpjpe": 75.5, "pa_mpjpe": 66.0}}))
    if random_rigs:
        (m / "pose_random_rigs_panoptic.json").write_text(json.dumps(_pose(64.0)))


@pytest.fixture
def study(tmp_path, monkeypatch):
    """A study folder: the repository's params.yaml (its paths are relative) and no data/."""
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def run(*extra):
    main(["--params", "params.yaml", "--out", "reports", "--licampose-examples", "no_such_folder", *extra])
    return Path("reports/study.md").read_text(), Path("reports/study.html").read_text()


def table_row(md: str, first: str, second: str | None = None, after: str = "") -> list[str]:
    """The cells of the first Markdown table row (below the text `after`) whose first cell (and
    second, if given) match."""
    for line in md[md.index(after):].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == first and (second is None or cells[1] == second):
            return cells
    raise AssertionError(f"no table row {first!r} {second!r}")


def test_tables_hold_the_numbers_of_the_metrics_files(study):
    write_fixture(study)
    md, _ = run()
    fused = table_row(md, "ours: fused")
    assert fused[2] == "41.0 / 40.7" and fused[3] == "37" and fused[4] == "23.0 / 22.7"
    assert table_row(md, "paper: LiCamPose (RGB + LiDAR)")[2:5] == ["31.84 / 27.36", "", "14.44 / 11.61"]
    assert table_row(md, "ours: dlt")[2] == "44.0 / 43.7"
    assert table_row(md, "fused", "adapted")[3] == "33.3 / 30.0"
    assert table_row(md, "fused", "adapted")[4] == "31.3 / 29.0"     # ground-truth-box crops
    assert table_row(md, "fused", "adapted")[6].startswith("22.00 / 15.96")
    assert table_row(md, "camera_only", "direct")[3] == "163.8 / 150.0"
    assert table_row(md, "DLT triangulation")[3:5] == ["56.7 / 52.2", "56.7 / 52.2"]
    assert "adapted / DLT 0.59 (target <= 0.6)" in md
    assert "a detected joint of the test persons is seen in 2.5 views on average" in md
    pp = table_row(md, "ours (4 simulated basketball test frames)")
    assert pp[1:4] == ["PointPillars", "91.2", "55.7"]
    assert table_row(md, "2D only")[1:] == ["90.1 / 80.0", "84.49"]
    assert "Ordering (best first) differs from the paper's" in md
    assert "Weights each row kept (by the held-out views, as the stage): 2D only: the pretrained and epoch 4's weights " \
        "averaged (0.25 / 0.75)." in md
    assert "ours span 20.1 mm MPJPE, best to worst" in md    # 90.12 - 70.0
    assert "By PA-MPJPE, ours: 2D + prior < 2D + 3D + prior (all) < 2D + 3D < 2D only." in md
    assert table_row(md, "matched: simulated panoptic rig")[3:6] == ["23.0 / 22.7", "37", "23.15"]
    assert table_row(md, "randomised simulated rigs", "panoptic")[3] == "64.0 / 63.7"
    entropy = "## Entropy"
    assert table_row(md, "fused", "direct", entropy)[2] == "0.56"     # Spearman rho
    assert table_row(md, "fused", "adapted", entropy)[4:6] == ["0.50", "61.2"]   # at the configured lambda 6
    for fig in ("per_joint", "detect_pr", "entropy_scatter", "entropy_lambda", "adapt_epochs",
                "layout_source", "layout_target"):
        assert f"](figures/{fig}.png)" in md
        assert (study / "reports" / "figures" / f"{fig}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_html_is_self_contained_and_the_output_reproducible(study):
    write_fixture(study)
    md1, html1 = run("--no-overlays")
    images = re.findall(r'<img [^>]*src="([^"]*)"', html1)
    assert len(images) == md1.count("](figures/") >= 7
    assert all(src.startswith("data:image/png;base64,") for src in images)
    assert not re.search(r"<script|<link|https?://|src=\"(?!data:)|href=", html1)
    pngs = {p.name: p.read_bytes() for p in (study / "reports" / "figures").iterdir()}
    md2, html2 = run("--no-overlays")
    assert (md1, html1) == (md2, html2)
    assert pngs == {p.name: p.read_bytes() for p in (study / "reports" / "figures").iterdir()}


def test_absent_inputs_give_notes_and_stale_figures_go(study):
    write_fixture(study)
    run("--no-overlays")
    assert (study / "reports" / "figures" / "detect_pr.png").is_file()
    shutil.rmtree(study / "metrics")
    md, html = run()
    for line in ("not run: metrics/detect.json is absent (dvc repro detect_eval)",
                 "not run: metrics/pose.json is absent (dvc repro evaluate)",
                 "not run: metrics/adapt.json is absent (dvc repro evaluate_target)",
                 "not run: metrics/adapt_ablation.json is absent",
                 "dvc repro experiments/random_rigs/dvc.yaml",
                 "not drawn: data/sim/test is not simulated (dvc repro simulate)",
                 "not drawn: the real BasketBall example"):
        assert line in md
    assert "not run: metrics/detect.json is absent" in html
    assert not (study / "reports" / "figures" / "detect_pr.png").exists()
    # the study's own report (--licampose-examples ""): never the licensed example images
    main(["--params", "params.yaml", "--out", "reports", "--licampose-examples", ""])
    md = (study / "reports" / "study.md").read_text()
    assert "not drawn in the committed report" in md and "overlay_real" not in md
    # the rigs are drawn from params.yaml's split configs before anything is simulated
    assert "](figures/layout_target.png)" in md and "params.yaml splits.target_test" in md
    assert "panoptic rig (target): bird's-eye view" in md


def test_rows_and_layouts_name_the_study_target_rig(study):
    """`study.target_rig=heterogeneous`: every target split simulates that rig, and the report names
    it (read from the splits' config before anything is simulated), not the default panoptic."""
    from sim.params import compose_params

    (study / "params.yaml").write_text(compose_params(["study.target_rig=heterogeneous"]))
    write_fixture(study)
    md, _ = run("--no-overlays")
    assert table_row(md, "matched: simulated heterogeneous rig")[1] == "heterogeneous"
    assert table_row(md, "simulated basketball rig", "heterogeneous")[2:4] == ["fused", "158.8 / 150.0"]
    assert "ours: heterogeneous target rig (detector crops)" in md
    assert "ours: basketball -> heterogeneous." in md
    assert "heterogeneous rig (target): bird's-eye view of the sensor layout (from the params.yaml " \
           "splits.target_test" in md
    assert "panoptic rig" not in md and "panoptic target" not in md
    # a metrics file that records its test rig is labelled with it, whatever the splits hold now
    # (here: the random-rigs experiment, not rerun since the target moved)
    rr = study / "metrics" / "pose_random_rigs_panoptic.json"
    rr.write_text(json.dumps({**json.loads(rr.read_text()), "config": {"test_rig": "panoptic"}}))
    md, _ = run("--no-overlays")
    assert table_row(md, "randomised simulated rigs", "panoptic")[3] == "64.0 / 63.7"
    assert table_row(md, "matched: simulated heterogeneous rig")[1] == "heterogeneous"


def test_a_figure_left_undefined_is_a_dash(study):
    """DLT on a one-camera target rig is not defined: the metrics write null (sim.atomic.json_text),
    and the report shows "-" for it and for the ratio to it, the other figures as usual."""
    write_fixture(study)
    path = study / "metrics" / "adapt.json"
    doc = json.loads(path.read_text())
    for rows in (doc["target"], *doc["variants"].values(), doc["gt_boxes"]["target"], *doc["gt_boxes"]["variants"].values()):
        rows["dlt"] = {"mpjpe": None, "pa_mpjpe": None, "triangulated_fraction": 0.0}
    path.write_text(json.dumps(doc))
    md, _ = run("--no-overlays")
    assert table_row(md, "DLT triangulation", "-")[3:5] == ["-", "-"]
    assert "adapted / DLT - (target <= 0.6); adapted / direct 0.21 (target <= 0.5)" in md


def test_partial_study_fills_what_exists(study):
    write_fixture(study, ablation=False, random_rigs=False)
    (study / "metrics" / "pose_panoptic.json").unlink()
    md, _ = run("--no-overlays")
    assert table_row(md, "ours: fused")[2:5] == ["41.0 / 40.7", "37", "-"]
    assert "not run: metrics/pose_panoptic.json is absent (dvc repro evaluate_panoptic)" in md
    assert "not run: metrics/adapt_ablation.json is absent" in md


@pytest.mark.parametrize("name, text, expect", [
    ("pose.json", "{not json", "metrics/pose.json: corrupt JSON"),
    ("adapt.json", json.dumps({"variants": {"fused": {"adapted": {"pa_mpjpe": 1}}}}),
     "metrics/adapt.json: missing key 'variants.fused.adapted.mpjpe'"),
    ("detect.json", json.dumps({"pointpillars": {"AP50_3d": "high"}}), "metrics/detect.json: pointpillars.AP50_3d"),
])
def test_bad_input_is_one_line_naming_the_file(study, capsys, name, text, expect):
    write_fixture(study)
    (study / "metrics" / name).write_text(text)
    with pytest.raises(SystemExit) as e:
        run("--no-overlays")
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and expect in err and "\n" not in err


def test_command_line_entry_point(study):
    write_fixture(study)
    (study / "metrics" / "adapt_entropy.json").write_text("[1, 2")
    r = subprocess.run([sys.executable, "-m", "pipeline.report", "--params", "params.yaml", "--out", "reports",
                        "--no-overlays"], capture_output=True, text=True, cwd=study,
                       env={**os.environ, "PYTHONPATH": str(REPO)})
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()]
    assert "metrics/adapt_entropy.json: corrupt JSON" in r.stderr


def test_real_frame_overlay(study):
    if not (EXAMPLES / "BasketBall_example").is_dir():
        pytest.skip("../shared/licampose_examples absent")
    import torch

    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.train import save_checkpoint
    from pipeline.pose.volume import CubeConfig

    torch.manual_seed(0)
    (study / "data" / "pose").mkdir(parents=True)
    save_checkpoint(study / "data" / "pose" / "fused.pt",
                    PoseEstimator(PoseModelConfig(name="fast", width=4), CubeConfig(grid=8)).eval(), None, 0, [])
    main(["--params", "params.yaml", "--out", "reports", "--licampose-examples", str(EXAMPLES)])
    md = Path("reports/study.md").read_text()
    assert "](figures/overlay_real.png)" in md and "3 of 3 persons placed" in md
    assert Path("reports/figures/overlay_real.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulated_frame_overlay_and_layout_from_a_dataset(tiny_dataset, tmp_path):  # noqa: F811
    import torch

    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.train import save_checkpoint
    from pipeline.report.scenes import rig_layout, sim_overlay

    torch.manual_seed(0)
    ck = tmp_path / "fused.pt"
    save_checkpoint(ck, PoseEstimator(PoseModelConfig(name="fast", width=4), CubeConfig(grid=8)).eval(), None, 0, [])
    out = sim_overlay(Path(tiny_dataset), ck, None, 0.2, 0.5)
    assert not isinstance(out, str), out
    png, caption = out
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and "ground-truth boxes" in caption and "MPJPE of this person" in caption
    assert sim_overlay(Path(tiny_dataset), tmp_path / "none.pt", None, 0.2, 0.5).startswith("not drawn: ")
    png, caption = rig_layout(Path(tiny_dataset), {}, "panoptic rig")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and "meta.json" in caption
