"""python -m pipeline.adapt.stage adapt|evaluate on a tiny simulated target (end to end, CPU-small)."""
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from pipeline.adapt.stage import AdaptStageConfig, load_configs, main
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import synthetic_sample
from pipeline.pose.train import AugmentConfig, TrainConfig, fit
from pipeline.pose.volume import CubeConfig
from tests.simdata import tiny_config


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    from sim.generate import generate_dataset

    root = tmp_path_factory.mktemp("adapt_stage")
    data = generate_dataset(tiny_config("render=none", "rig.num_people=3"), out=root / "target")
    cube = CubeConfig(grid=16)
    for v in ("fused", "camera_only"):
        fit([synthetic_sample(1, i, n_points=80) for i in range(4)], root / "pose" / f"{v}.pt",
            PoseModelConfig(modality=v, width=4), cube, TrainConfig(epochs=1, batch_size=2, progress=False),
            AugmentConfig())
    params = {"pose": {"model": "fast", "width": 4, "variants": ["fused", "camera_only"],
                       "cube": {"grid": 16}, "train": {"epochs": 1, "batch_size": 2, "progress": False},
                       "out_dir": str(root / "pose"), "detector_checkpoint": "", "torch_threads": 0,
                       "max_train_persons": 8,
                       "adapt": {"target_data": str(data), "test_data": str(data), "out_dir": str(root / "adapt"),
                                 "metrics": str(root / "metrics" / "adapt.json"), "epochs": 1, "batch_size": 2,
                                 "progress": False, "oracle_dir": str(root / "oracle")}},
              # the oracle: the pose stage's in-rig run on the target's labelled data
              "pose_runs": {"target": {"train_data": str(data), "out_dir": str(root / "oracle"),
                                       "train": {"seed": 3}}}}
    path = root / "params.yaml"
    path.write_text(yaml.safe_dump(params))
    return root, path


def test_adapt_then_evaluate_writes_the_metrics(study):
    root, params = study
    from pipeline.pose.stage import load_stage_config
    from pipeline.pose.stage import main as pose_main

    run = load_stage_config(params, "target")   # pose_runs.target merged over pose, key by key
    assert run.train.seed == 3 and run.train.batch_size == 2 and run.out_dir == str(root / "oracle")
    pose_main(["pretrain", "--params", str(params), "--run", "target"])
    main(["adapt", "--params", str(params)])
    for name in ("fused", "camera_only"):
        assert (root / "adapt" / f"{name}.pt").is_file(), name
        assert (root / "oracle" / f"{name}.pt").is_file(), name
    log = json.loads((root / "adapt" / "adapt_log.json").read_text())
    assert log["used"] >= 4 and log["crops"] == "clustering baseline"
    assert 1.0 <= log["views_per_joint"] <= 5   # the panoptic rig's five cameras
    main(["evaluate", "--params", str(params)])
    m = json.loads((root / "metrics" / "adapt.json").read_text())
    assert set(m["target"]) == {"dlt", "direct", "adapted", "oracle"}
    for row in m["target"].values():
        assert row["mpjpe"] > 0 and row["pa_mpjpe"] > 0
    assert set(m["variants"]) == {"fused", "camera_only"} and m["config"]["matched"] >= 1
    assert 1.0 <= m["config"]["views_per_joint"] <= 5
    assert m["config"]["test_rig"] == "panoptic"     # the test split's rig (meta.json), for the report
    # the association scored against the simulator's grouping (evaluation only)
    assert m["config"]["links"] >= 1 and 0 <= m["config"].get("wrong_links", 0) <= m["config"]["links"]
    assert m["target"]["direct"]["mpjpe"] != m["target"]["adapted"]["mpjpe"]
    # the weights the held-out views chose (pose.adapt.select), as the adaptation logged them
    assert m["config"]["select"] == "heldout" and m["config"]["selected_epoch"] == log["selected_epoch"]
    assert set(log["selected_epoch"]) == {"fused", "camera_only"}
    assert all(-1 <= k < 1 for k in log["selected_epoch"].values())
    assert m["config"]["selected_alpha"] == log["selected_alpha"] and set(log["selected_alpha"]) == set(log["selected_epoch"])
    assert all(a in (0.25, 0.5, 0.75, 1.0) for a in log["selected_alpha"].values())   # pose.adapt.mix_alphas, 1 = none
    # the second figure: the same persons on ground-truth-box crops (DLT reads the 2D detections only)
    g = m["gt_boxes"]   # pose.adapt.gt_boxes: the first variant by default
    assert set(g["target"]) == {"dlt", "direct", "adapted", "oracle"} and set(g["variants"]) == {"fused"}
    assert g["target"]["dlt"] == m["target"]["dlt"] and all(r["mpjpe"] > 0 for r in g["target"].values())
    every = yaml.safe_load(params.read_text())
    every["pose"]["adapt"].update(gt_boxes="all", metrics=str(root / "metrics_all" / "adapt.json"))
    (root / "params_all.yaml").write_text(yaml.safe_dump(every))
    main(["evaluate", "--params", str(root / "params_all.yaml")])
    m_all = json.loads((root / "metrics_all" / "adapt.json").read_text())
    assert set(m_all["gt_boxes"]["variants"]) == {"fused", "camera_only"} and m_all["gt_boxes"]["target"] == g["target"]
    assert m_all["variants"] == m["variants"]     # the detector-crop figures do not depend on it
    e = json.loads((root / "metrics" / "adapt_entropy.json").read_text())
    lam = e["fused"]["direct"]["by_lambda"]
    assert [r["kept_fraction"] for r in lam] == sorted(r["kept_fraction"] for r in lam)   # more kept as lambda grows
    assert lam[-1]["kept_fraction"] == 1.0 and -1 <= e["fused"]["direct"]["spearman_max_entropy_vs_mpjpe"] <= 1
    assert len(e["fused"]["epochs"]) == 1 and e["fused"]["epochs"][0]["test_mpjpe"] > 0
    # the epoch-1 snapshot is the adapted model (1 epoch): the same figure as the adapted row
    assert e["fused"]["epochs"][0]["test_mpjpe"] == m["target"]["adapted"]["mpjpe"]
    rows = (root / "metrics" / "adapt_persons.csv").read_text().splitlines()
    assert rows[0] == "variant,model,person,max_entropy,mpjpe"
    assert len(rows) == 1 + 2 * 2 * m["config"]["test_persons"]    # 2 variants x (direct, adapted)
    assert (root / "metrics" / "adapt_lambda.csv").read_text().count("fused_direct") == len(lam)
    assert (root / "metrics" / "adapt_epochs.csv").read_text().splitlines()[1].startswith("fused,1,")


def test_bad_config_is_one_line(study, tmp_path):
    root, params = study
    data = yaml.safe_load(params.read_text())
    data["pose"]["adapt"]["loss"] = {"entropy_lamda": 6}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    r = subprocess.run([sys.executable, "-m", "pipeline.adapt.stage", "adapt", "--params", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "pose.adapt.loss.entropy_lamda: unknown key" in r.stderr
    with pytest.raises(ValueError, match="lidar_only"):
        AdaptStageConfig(variants=["lidar_only"])
    with pytest.raises(ValueError, match="gt_boxes: must be one of"):
        AdaptStageConfig(gt_boxes="both")
    data = yaml.safe_load(params.read_text())
    data["pose"]["adapt"]["target_data"] = str(tmp_path / "nowhere")
    bad.write_text(yaml.safe_dump(data))
    r = subprocess.run([sys.executable, "-m", "pipeline.adapt.stage", "adapt", "--params", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "nowhere not found" in r.stderr
    data = yaml.safe_load(params.read_text())
    data["pose"]["cube"]["grid"] = 32               # the pretrained checkpoints are 16^3
    bad.write_text(yaml.safe_dump(data))
    r = subprocess.run([sys.executable, "-m", "pipeline.adapt.stage", "adapt", "--params", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "fused.pt: checkpoint has cube.grid = 16" in r.stderr
    r = subprocess.run([sys.executable, "-m", "pipeline.pose.stage", "pretrain", "--params", str(params),
                        "--run", "nosuch"], capture_output=True, text=True)
    assert r.returncode == 2 and "pose_runs.nosuch: no such run (known: ['target'])" in r.stderr


def test_committed_params_hold_the_adapt_section():
    pose, cfg = load_configs("params.yaml")
    assert cfg.loss.entropy_lambda == 6.0 and cfg.loss.w2d == 0.02 and cfg.loss.wprior == 10.0
    assert cfg.variants == ["fused", "camera_only"]


def test_a_run_replaces_pose_and_adapt_keys(tmp_path):
    """--run NAME: pose_runs.NAME over the pose section, its adapt subsection merged key by key
    (the reverse study adapts the panoptic run to the basketball rig)."""
    pose, cfg = load_configs("params.yaml", run="adapt_to_basketball")
    base_pose, base = load_configs("params.yaml")
    assert pose.out_dir == "data/pose_panoptic_scratch" and base_pose.out_dir == "data/pose"
    assert cfg.target_paths() == [f"data/sim/train_0{k}" for k in (1, 2, 3, 4)]
    assert (cfg.test_data, cfg.oracle_dir) == ("data/sim/test", "data/pose")
    assert cfg.metrics == "metrics/adapt_basketball.json" and cfg.out_dir == "data/adapt_basketball"
    assert cfg.loss == base.loss and cfg.association == base.association and cfg.epochs == base.epochs
    # the random-rig networks adapted like the study's: its target, test split and oracle, own outputs
    pose, cfg = load_configs("params.yaml", run="adapt_random_rigs_to_panoptic")
    assert pose.out_dir == "data/pose_random_rigs" and cfg.out_dir == "data/adapt_random_rigs"
    assert (cfg.target_paths(), cfg.test_data, cfg.oracle_dir) == (base.target_paths(), base.test_data, base.oracle_dir)
    assert cfg.metrics == "metrics/adapt_random_rigs.json" and cfg.out_dir != base.out_dir
    r = subprocess.run([sys.executable, "-m", "pipeline.adapt.stage", "evaluate", "--params", "params.yaml",
                        "--run", "nosuch"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "pose_runs.nosuch: no such run" in r.stderr


def test_loss_ablation_writes_every_term_subset_and_all_equals_the_stage(study):
    from pipeline.adapt.ablation import ABLATIONS
    from pipeline.adapt.ablation import main as ablation_main

    root, params = study
    main(["adapt", "--params", str(params)])      # resumes (or runs) the stage's own adaptation
    main(["evaluate", "--params", str(params)])
    stage = json.loads((root / "metrics" / "adapt.json").read_text())["target"]
    ablation_main(["--params", str(params)])
    t = json.loads((root / "metrics" / "adapt_ablation.json").read_text())
    assert set(ABLATIONS) <= set(t) and t["config"]["variant"] == "fused"
    # `all` is the stage's configuration: the same target persons, seed and terms -> the same model
    assert t["all"]["mpjpe"] == stage["adapted"]["mpjpe"] and t["direct"] == stage["direct"]
    assert len({t[k]["mpjpe"] for k in ABLATIONS}) > 1    # the terms change the result
    # each row says which weights its selection kept: (1 - alpha) x pretrained + alpha x that epoch's
    assert all(-1 <= t[k]["selected_epoch"] and t[k]["selected_alpha"] in (0.25, 0.5, 0.75, 1.0) for k in ABLATIONS)


def test_adapt_fit_scores_the_adaptation_persons_and_the_test_persons_per_epoch(study, tmp_path):
    """pipeline.analysis.adapt_fit (docs/adapt.md, "How much target data"): per epoch the MPJPE on
    the persons adapted on and on the test persons; epoch 0 is direct transfer."""
    from pipeline.analysis.adapt_fit import run

    root, params = study
    r = run(str(params), persons=[2, 4], epochs=[2, 1], out_root=str(tmp_path / "fit"))
    assert r["pool_persons"][0] >= 4 and set(r["runs"]) == {"1x2", "1x4"}
    assert [row["epoch"] for row in r["runs"]["1x2"]] == [0, 1, 2] and len(r["runs"]["1x4"]) == 2
    for rows in r["runs"].values():
        assert rows[0]["test_mpjpe"] == r["direct_test_mpjpe"]
        assert all(row["adapt_mpjpe"] > 0 and row["test_mpjpe"] > 0 for row in rows)
        assert rows[-1]["test_mpjpe"] != rows[0]["test_mpjpe"]   # the weights moved
    # resumed (the checkpoints exist): the same figures from the stored history
    assert run(str(params), persons=[2, 4], epochs=[2, 1], out_root=str(tmp_path / "fit")) == r
    with pytest.raises(Exception, match="--persons"):
        run(str(params), persons=[10 ** 6], epochs=[1], out_root=str(tmp_path / "fit"))
    with pytest.raises(Exception, match="--sequences"):
        run(str(params), persons=[2], epochs=[1], sequences=[3], out_root=str(tmp_path / "fit"))


def test_target_data_may_be_several_sequences(study):
    """pose.adapt.target_data: a list of sequences, each behind its own background model, pooled,
    then the seeded max_persons subset; a bad entry is one line naming the key."""
    from pipeline.adapt.stage import _detector, adapt_data

    root, params = study
    pose, cfg = load_configs(params)
    one, c1 = adapt_data(pose, cfg, _detector(pose)[0])
    cfg.target_data = [cfg.target_data, cfg.target_data]
    two, c2 = adapt_data(pose, cfg, _detector(pose)[0])
    assert len(two) == 2 * len(one) and c2["sequences"] == 2 and c2["boxes"] == 2 * c1["boxes"]
    assert [s.frame_index for s in two] == 2 * [s.frame_index for s in one]
    cfg.max_persons = len(one)
    sub, c3 = adapt_data(pose, cfg, _detector(pose)[0])
    assert len(sub) == len(one) == c3["used"]
    with pytest.raises(ValueError, match="target_data"):
        AdaptStageConfig(target_data=[])
    with pytest.raises(ValueError, match="target_data"):
        AdaptStageConfig(target_data=["data/x", ""])


def test_gt_box_twins_differ_from_the_detector_samples_by_the_crop_only(study):
    """gt_box_samples: each evaluated person again, cropped by its own ground-truth box, with the
    same linked 2D detections, cameras, label and order."""
    from pipeline.adapt.stage import _detector, _open, gt_box_samples, test_samples

    root, params = study
    pose, cfg = load_configs(params)
    ds = _open(cfg.test_data, "test_data")
    det, _ = _detector(pose)
    samples, _ = test_samples(ds, det, pose, cfg)
    twins = gt_box_samples(ds, samples, pose)
    assert len(twins) == len(samples) >= 1
    for s, t in zip(samples, twins):
        lab = ds.frame(int(s.frame_index), labels=True)
        box = lab.boxes[s.meta["label_index"]]
        np.testing.assert_array_equal(t.meta["box"], box)
        np.testing.assert_array_equal(t.det2d, s.det2d)
        np.testing.assert_array_equal(t.joints15, s.joints15)
        assert (t.frame_index, t.person_id) == (s.frame_index, s.person_id)
        # the twin's points are those inside the ground-truth box
        assert len(t.points) >= 1 and np.abs(t.points[:, :2] - box[:2]).max() < max(box[3:5]) + 0.5


def test_label_free_crops_pairs_the_two_test_paths(study):
    """pipeline.analysis.label_free_crops: the evaluate_target samples and the pose stage's
    box-centre-matched samples of the same persons, compared pair by pair."""
    from pipeline.analysis.label_free_crops import run

    root, params = study
    r = run(str(params))
    assert 1 <= r["pairs"] <= min(r["label_free_persons"], r["box_centre_persons"])
    assert 0 <= r["pairs_cube_centre_differs"] == len(r["cube_centre_shift_m"]) <= r["pairs"]
    m = r["mpjpe_one_view"]
    assert m["label_free"] > 0 and m["box_centre"] > 0
    if r["pairs_cube_centre_differs"] == 0:   # same crops and detections: the same prediction
        assert r["pairs_det2d_differs"] > 0 or m["label_free"] == m["box_centre"]


def test_loss_floor_scores_the_loss_minimised_from_each_start(study, capsys):
    """pipeline.analysis.loss_floor on the evaluate_target persons: the minimisation never raises
    a start's loss, and the truth's own loss is the same whichever start it is compared with."""
    from pipeline.analysis.loss_floor import main as floor_main
    from pipeline.analysis.loss_floor import run

    root, params = study
    r = run(str(params), starts=("truth", "dlt", "direct"), steps=60)
    assert set(r["starts"]) == {"truth", "dlt", "direct"} and r["persons"] >= 1
    for row in r["starts"].values():
        assert row["minimised"]["loss_total"] <= row["start"]["loss_total"] + 1e-9
        assert 0 <= row["truth_loss_above_start"] <= 1 and 0 <= row["truth_loss_above_minimised"] <= 1
    assert r["starts"]["truth"]["start"]["mpjpe"] == 0 and r["starts"]["truth"]["truth_loss_above_start"] == 0
    seen = r["detections_at_truth"]          # the tiny panoptic rig: five views, each px error >= 0
    assert len(seen["median_px_per_view"]) == 5 and 1 <= seen["mean_views_per_person"] <= 5
    assert all(e is None or e >= 0 for e in seen["median_px_per_view"])
    with pytest.raises(SystemExit) as e:
        floor_main(["--params", str(params), "--starts", "truth,nonsense"])
    assert e.value.code == 2 and "--starts" in capsys.readouterr().err


def test_heldout_views_analysis_agrees_with_the_stage(study, tmp_path, capsys):
    """pipeline.analysis.heldout_views adapts as the stage does: its selection at the default cap
    is the epoch the adapt stage kept (the analysis counts the pretrained weights as epoch 0)."""
    from pipeline.analysis.heldout_views import CAPS
    from pipeline.analysis.heldout_views import main as heldout_main

    root, params = study
    main(["adapt", "--params", str(params)])   # resumes the stage's finished run, or runs it
    log = json.loads((root / "adapt" / "adapt_log.json").read_text())
    out = tmp_path / "heldout.json"
    heldout_main(["--params", str(params), "--out", str(out)])
    r = json.loads(out.read_text())
    t = r["targets"]["params"]
    assert [row["epoch"] for row in t["rows"]] == [0, 1] and t["held_out"] >= 1
    assert set(t["select"]) == {f"{c:g}" for c in CAPS}
    # the held-out errors the stage's selection compared, before the first epoch and after each
    cap = f"{r['default_cap']:g}"
    hist = log["history"]["fused"]
    assert [row["heldout"][cap] for row in t["rows"]] == \
        pytest.approx([hist[0]["heldout_2d_pretrained"]] + [h["heldout_2d"] for h in hist], rel=1e-6)
    assert r["summary"][f"{r['default_cap']:g}"]["targets"] == 1
    # --summarise recomputes the selections from the stored rows: the same result
    again = tmp_path / "again.json"
    heldout_main(["--summarise", str(out), "--out", str(again)])
    assert json.loads(again.read_text()) == r
    # --tta-views: the one-view figures unchanged, the held-out persons and the test persons also
    # scored with the test-time views, and the choices of both scores against the latter;
    # --interpolate: the pretrained and the last weights mixed, alpha 0 and 1 being those two
    tta = tmp_path / "tta.json"
    heldout_main(["--params", str(params), "--out", str(tta), "--tta-views", "2",
                  "--interpolate", "1", "0.5", "0", "0.75", "0.25"])
    rt = json.loads(tta.read_text())
    tt = rt["targets"]["params"]
    inter = tt["interpolated"]
    assert rt["interpolate"] == [0, 0.25, 0.5, 0.75, 1] and [row["alpha"] for row in inter] == [0, 0.25, 0.5, 0.75, 1]
    for row, end in ((inter[0], tt["rows"][0]), (inter[-1], tt["rows"][-1])):
        assert {k: v for k, v in row.items() if k != "alpha"} == {k: v for k, v in end.items() if k != "epoch"}
    assert inter[2]["test_mpjpe_tta"] not in (inter[0]["test_mpjpe_tta"], inter[-1]["test_mpjpe_tta"])
    assert tt["select_alpha"][cap] in (0, 0.25, 0.5, 0.75, 1)
    # the mixes the stage scored (pose.adapt.mix_alphas, the defaults 0.25 0.5 0.75) are these, and
    # the analysis keeps among the epochs and the mixes what the stage kept
    assert hist[-1]["mix_heldout_2d"] == pytest.approx({f"{row['alpha']:g}": row["heldout"][cap] for row in inter[1:-1]},
                                                       rel=1e-6)
    kept = tt["select_with_mixes"][cap]
    assert (kept["epoch"] - 1, kept["alpha"]) == (log["selected_epoch"]["fused"], log["selected_alpha"]["fused"])
    assert rt["summary"]["interpolated"]["selected_with_epochs"][cap]["excess_mm"] == \
        round(kept["test_mpjpe_tta"] - tt["best_of_pretrained_and_last_tta"], 2)
    si = rt["summary"]["interpolated"]
    assert si["scored"] == "test_mpjpe_tta" and si["alpha"]["1"]["excess_mm"] == \
        round(tt["last_mpjpe_tta"] - tt["best_of_pretrained_and_last_tta"], 2)
    assert si["best_alpha_per_target"]["excess_mm"] <= min(v["excess_mm"] for v in si["alpha"].values())
    assert [(row["test_mpjpe"], row["heldout"]) for row in tt["rows"]] == \
        [(row["test_mpjpe"], row["heldout"]) for row in t["rows"]]
    assert tt["select"] == t["select"] and rt["tta_views"] == 2
    for row in tt["rows"]:
        assert np.isfinite(row["test_mpjpe_tta"]) and row["test_mpjpe_tta"] != row["test_mpjpe"]
        assert row["heldout_tta"]["inf"] is not None and row["heldout_tta"]["inf"] != row["heldout"]["inf"]
    cap = f"{rt['default_cap']:g}"
    assert tt["select_tta"][cap]["one_view_score"]["epoch"] == t["select"][cap]["epoch"]
    kt = tt["select_tta"][cap]["tta_score"]["epoch"]
    assert kt == int(np.argmin([row["heldout_tta"][cap] for row in tt["rows"]]))
    assert tt["select_tta"][cap]["tta_score"]["test_mpjpe_tta"] == tt["rows"][kt]["test_mpjpe_tta"]
    assert set(rt["summary"]["tta"][cap]) == {"one_view_score", "tta_score"}
    heldout_main(["--summarise", str(tta), "--out", str(again)])
    assert json.loads(again.read_text()) == rt
    # results of several runs (groups of rigs) merge into one; a target twice, or other settings, refused
    other = dict(rt, targets={"other_rig": tt})
    (tmp_path / "other.json").write_text(json.dumps(other))
    heldout_main(["--summarise", str(tta), str(tmp_path / "other.json"), "--out", str(again)])
    merged = json.loads(again.read_text())
    assert set(merged["targets"]) == {"params", "other_rig"} and merged["summary"][cap]["targets"] == 2
    assert merged["summary"]["tta"][cap]["tta_score"]["targets"] == 2
    for bad, says in ((rt, "already in an earlier file"), (dict(other, tta_views=1), "other settings"),
                      ({"targets": 3}, "not a result")):
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(SystemExit) as e:
            heldout_main(["--summarise", str(tta), str(tmp_path / "bad.json"), "--out", str(again)])
        assert e.value.code == 2 and says in capsys.readouterr().err
    for bad, says in ((["--tta-views", "0"], "--tta-views"), (["--interpolate", "1.5"], "--interpolate")):
        with pytest.raises(SystemExit) as e:
            heldout_main(["--params", str(params), "--out", str(tta), *bad])
        assert e.value.code == 2 and says in capsys.readouterr().err
