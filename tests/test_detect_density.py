"""PointPillars' density inputs (detect.density_features): "count" is the study's (unchanged),
"relative" gives the same inputs and outputs when a LiDAR returns uniformly more points."""
import numpy as np
import pytest
import torch

from pipeline.detect import DetectorConfig, build_model, load_detector
from pipeline.detect.pointpillars import point_features, prepare_cloud
from pipeline.detect.stage import load_params
from pipeline.detect.synthetic import SyntheticDataset, synthetic_frame
from pipeline.detect.train import train_detector
from sim.config import ConfigError

FRAME = dict(court=(8, 5), num_points=10000, num_people=3)
pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def small_cfg(**kw):
    base = dict(x_range=(-4.8, 4.8), y_range=(-3.2, 3.2), epochs=1, batch_size=2,
                aug_copy_paste=0, aug_point_dropout=0.0)
    base.update(kw)
    return DetectorConfig(**base).validate()


def test_count_features_are_the_log_counts():
    cfg = small_cfg()
    assert DetectorConfig().density_features == "count"
    cloud = prepare_cloud(synthetic_frame(0, 0, **FRAME).points, None, cfg)
    inputs = point_features([cloud], cfg)
    per_pillar = torch.bincount(inputs.pillar_of_point).float()
    torch.testing.assert_close(inputs.features[:, 6], torch.log1p(per_pillar[inputs.pillar_of_point]) / 4.0)


def test_relative_features_do_not_see_a_denser_sensor():
    points = synthetic_frame(0, 0, **FRAME).points
    # every return twice: the same surfaces at twice the density
    denser = np.concatenate([points, points])
    outputs = {}
    for mode in ("count", "relative"):
        cfg = small_cfg(density_features=mode)
        model = build_model(cfg).eval()
        ground = prepare_cloud(points, None, cfg).ground      # one ground plane for both
        with torch.no_grad():
            outputs[mode] = [model(point_features([prepare_cloud(p, None, cfg, ground)], cfg), 1)[0]
                             for p in (points, denser)]
    sparse, dense = outputs["relative"]
    torch.testing.assert_close(dense, sparse, atol=1e-5, rtol=0)
    sparse, dense = outputs["count"]
    assert not torch.allclose(dense, sparse, atol=1e-5, rtol=0)    # the study's inputs do change
    relative = point_features([prepare_cloud(points, None, small_cfg(density_features="relative"))],
                              small_cfg(density_features="relative")).features[:, 6]
    assert float(relative.min()) > 0 and float(relative.max()) == pytest.approx(1.0)


def test_the_option_is_validated_saved_and_not_overridable(tmp_path):
    with pytest.raises(ConfigError, match="detect.density_features"):
        DetectorConfig(density_features="range").validate()
    cfg = small_cfg(density_features="relative", refiner={"enabled": False})
    path = train_detector(SyntheticDataset(1, 2, **FRAME), cfg, tmp_path, progress=False)
    assert load_detector(path).cfg.density_features == "relative"
    with pytest.raises(ValueError, match="density_features"):
        load_detector(path, density_features="count")


def test_load_params_set(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("detect:\n  epochs: 3\n  refiner: {epochs: 2}\n")
    cfg = load_params(params, ["density_features=relative", "refiner.epochs=5"])
    assert (cfg.density_features, cfg.epochs, cfg.refiner.epochs) == ("relative", 3, 5)
    assert load_params(params).density_features == "count"
    with pytest.raises(ConfigError, match="--set"):
        load_params(params, ["density_features"])
