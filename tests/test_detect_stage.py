"""Stage entry points (train / eval) against a fake dataset with the SimDataset reader API,
and the params.yaml `detect` section."""
import csv
import json

import pytest
import yaml

from pipeline.detect.config import ClusterConfig, DetectorConfig
from pipeline.detect.stage import load_params, main, run_eval, run_train
from pipeline.detect.synthetic import SyntheticDataset

FRAME = dict(court=(8, 5), num_points=8000, num_people=3)
DETECT = {"x_range": [-4.8, 4.8], "y_range": [-3.2, 3.2], "epochs": 2, "batch_size": 2,
          "aug_copy_paste": 1, "score_threshold": 0.1, "cluster": {"min_points": 10}}


def fake_factory(path):
    # a different seed per split, as the simulator's splits use unseen seeds
    return SyntheticDataset(11 if str(path).endswith("train") else 12, 3, **FRAME)


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def test_params_section_and_validation(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"seed": 0, "detect": DETECT}))
    cfg = load_params(params)
    assert cfg.x_range == (-4.8, 4.8) and cfg.cluster.min_points == 10
    params.write_text(yaml.safe_dump({"detect": {"pilar_size": 0.2}}))
    with pytest.raises(ValueError, match="detect.pilar_size: unknown key"):
        load_params(params)
    params.write_text(yaml.safe_dump({"detect": {"cluster": {"min_points": 0}}}))
    with pytest.raises(ValueError, match="detect.cluster.min_points"):
        load_params(params)
    params.write_text(yaml.safe_dump({"seed": 0}))
    assert load_params(params) == DetectorConfig().validate()       # no section: defaults


def test_conf_group_files_are_valid_configs():
    from pathlib import Path
    root = Path(__file__).parents[1] / "conf" / "detector"
    for name, method in (("pointpillars", "pointpillars"), ("cluster", "cluster")):
        text = (root / f"{name}.yaml").read_text()
        assert text.startswith("# @package detect")
        cfg = DetectorConfig.from_dict(yaml.safe_load(text))
        assert cfg.method == method
        # the files spell out every default, so they cannot silently drift from the dataclass
        assert cfg == DetectorConfig(method=method, cluster=ClusterConfig()).validate()


def test_train_then_eval_writes_metrics_and_pr_curves(tmp_path):
    cfg = DetectorConfig.from_dict(DETECT)
    ckpt = run_train(cfg, tmp_path / "sim" / "train", tmp_path / "detect", dataset_factory=fake_factory,
                     progress=False)
    assert ckpt == tmp_path / "detect" / "pointpillars.pt" and ckpt.is_file()
    assert (tmp_path / "detect" / "checkpoints" / "epoch_001.pt").is_file()
    metrics = run_eval(cfg, tmp_path / "sim" / "test", ckpt, tmp_path / "metrics" / "detect.json",
                       tmp_path / "metrics" / "detect_pr.csv", dataset_factory=fake_factory)
    saved = json.loads((tmp_path / "metrics" / "detect.json").read_text())
    assert saved == metrics
    for method in ("pointpillars", "cluster"):
        for key in ("AP50_3d", "AP70_3d", "AP50_bev", "AP70_bev"):
            assert 0.0 <= saved[method][key] <= 100.0
        assert saved[method]["num_gt"] == 9
        assert {"MOTA", "IDF1", "id_switches"} <= set(saved[method])
    assert saved["cluster"]["AP50_bev"] > 50          # the baseline works on these frames
    rows = list(csv.DictReader((tmp_path / "metrics" / "detect_pr.csv").open()))
    assert set(rows[0]) == {"method", "iou", "mode", "recall", "precision"}
    assert {r["method"] for r in rows} == {"pointpillars", "cluster"} or \
        {r["method"] for r in rows} == {"cluster"}    # an untrained net may detect nothing
    assert {r["iou"] for r in rows if r["method"] == "cluster"} == {"0.50", "0.70"}


def test_cli_errors_are_one_line(tmp_path, capsys):
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"detect": DETECT}))
    with pytest.raises(SystemExit) as exit_info:
        main(["eval", "--params", str(params), "--test", str(tmp_path / "missing"),
              "--checkpoint", str(tmp_path / "none.pt")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and len(err.splitlines()) == 1


def test_bench_reports_latencies_for_both_methods():
    from pipeline.detect.bench import run
    figures = run(threads=1, repeats=1, checkpoint=None)
    for key in ("detect_latency_ms", "detect_cluster_latency_ms", "detect_latency_cpu_ms"):
        assert figures[key] > 0
    assert figures["detect_points"] == 120_000 and figures["detect_trained_checkpoint"] == 0.0
    assert 0.0 <= figures["detect_anchor_no_positive_frac"] <= 1.0


def test_cross_rig_experiment_composes_to_a_panoptic_detector_config():
    import yaml

    from pipeline.detect.config import DetectorConfig
    from sim.params import compose_params

    params = yaml.safe_load(compose_params(["+experiment=detect_cross_rig"]))
    assert params["rig"]["name"] == "panoptic" and params["lidar"]["model"] == "mid40"
    cfg = DetectorConfig.from_dict(params["detect"])
    assert tuple(cfg.x_range) == (-5.12, 5.12) and tuple(cfg.y_range) == (-5.12, 5.12)
    assert params["render"]["enabled"] is False


def test_training_on_several_splits_concatenates_them(tmp_path):
    import numpy as np

    from pipeline.detect.train import FrameSource
    a, b = SyntheticDataset(11, 3, **FRAME), SyntheticDataset(13, 2, **FRAME)
    source = FrameSource([a, b])
    assert len(source) == 5
    for i, (ds, j) in enumerate([(a, 0), (a, 1), (a, 2), (b, 0), (b, 1)]):
        want = ds.frame(j, labels=True)
        points, _, boxes = source.arrays(i)
        assert np.array_equal(points, want.points) and np.array_equal(boxes, want.boxes)
    # the copy-paste bank and the refiner's check read frames spread over every sequence
    assert source.spread(3) == [0, 2, 4] and source.spread(32) == [0, 1, 2, 3, 4]
    factory = {"s1": a, "s2": b}.__getitem__
    cfg = DetectorConfig.from_dict({**DETECT, "epochs": 1})
    ckpt = run_train(cfg, ["s1", "s2"], tmp_path / "detect", dataset_factory=factory, progress=False)
    import torch
    hist = torch.load(ckpt, weights_only=True)["history"]
    assert len(hist) == 1 and np.isfinite(hist[0]["loss"])


def test_frame_source_keeps_decoded_frames_within_its_budget():
    """The epochs revisit every frame in shuffled order: decoded frames are kept (read-only, so a
    caller cannot change what the next epoch reads) up to the byte budget, later ones re-read."""
    import numpy as np

    from pipeline.detect.train import FrameSource

    reads = []

    class Counting:
        def __init__(self, ds):
            self.ds = ds

        def __len__(self):
            return len(self.ds)

        def frame(self, i, labels=True):
            reads.append(i)
            return self.ds.frame(i, labels=labels)

    ds = SyntheticDataset(11, 4, **FRAME)
    first = ds.frame(0, labels=True)
    one_frame = first.points.nbytes + first.points.nbytes // 3 + 7 * 8 * len(first.boxes)
    source = FrameSource(Counting(ds), cache_bytes=int(1.5 * one_frame))
    for _epoch in range(3):
        for i in (2, 0, 3, 1):
            points, intensity, boxes = source.arrays(i)
            want = ds.frame(i, labels=True)
            assert np.array_equal(points, want.points) and np.array_equal(boxes, want.boxes)
    assert reads.count(2) == 1             # the first frame read is kept ...
    assert reads.count(0) == 3             # ... the budget is full after it: the others are re-read
    points, _, _ = source.arrays(2)
    with pytest.raises(ValueError):
        points[0, 0] = 1e6
    frames = [{"points": np.zeros((5, 3), np.float32), "boxes": np.zeros((0, 7))}]
    FrameSource(frames).arrays(0)
    frames[0]["points"][0, 0] = 1.0        # the caller's own arrays stay writeable


def test_long_run_experiment_composes_to_a_valid_detector_config():
    from sim.params import compose_params

    params = yaml.safe_load(compose_params(["+experiment=detect_long"]))
    cfg = DetectorConfig.from_dict(params["detect"])
    assert cfg.epochs == 40 and cfg.x_range == DetectorConfig().x_range
    train = [k for k in params["splits"] if k != "test" and not k.startswith("target_")]
    assert len(train) == 10 and len({params["splits"][k]["seed"] for k in train}) == 10
    # the held-out split (the default study's test seed) is in no training sequence
    default = yaml.safe_load(compose_params([]))
    assert all(params["splits"][k]["seed"] != default["splits"]["test"]["seed"] for k in train)


def test_the_refiner_can_train_on_more_splits_than_pointpillars(tmp_path):
    # --refiner-train: PointPillars on s1 only, the box refiner (and its keep-or-drop check) on
    # s1 + s2; PointPillars' weights do not depend on the refiner's splits
    import torch
    a, b = SyntheticDataset(11, 3, **FRAME), SyntheticDataset(13, 2, **FRAME)
    factory = {"s1": a, "s2": b}.__getitem__
    cfg = DetectorConfig.from_dict({**DETECT, "epochs": 1,
                                    "refiner": {"epochs": 1, "width": 8, "num_points": 32}})
    same = torch.load(run_train(cfg, ["s1"], tmp_path / "same", dataset_factory=factory, progress=False),
                      weights_only=True)
    more = torch.load(run_train(cfg, ["s1"], tmp_path / "more", dataset_factory=factory, progress=False,
                                refiner_dir=["s1", "s2"]), weights_only=True)
    assert same["refiner_check"]["frames"] == 3 and more["refiner_check"]["frames"] == 5
    assert all(torch.equal(same["model"][k], more["model"][k]) for k in same["model"])
