import numpy as np
import pytest
import torch

from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.nets import MODALITIES, MODELS, PoseModelConfig, build_model, count_parameters
from pipeline.pose.volume import CubeConfig


def test_paper_network_has_the_papers_parameter_count():
    n = count_parameters(build_model(PoseModelConfig(name="paper", modality="fused")))
    assert abs(n - 10.15e6) / 10.15e6 < 0.02


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("modality", MODALITIES)
def test_every_model_and_modality_maps_inputs_to_joint_volumes(name, modality):
    torch.manual_seed(0)
    G = 8
    est = PoseEstimator(PoseModelConfig(name=name, modality=modality, width=4), CubeConfig(grid=G)).eval()
    occ, hm = torch.rand(2, 1, G, G, G), torch.rand(2, 15, G, G, G)
    center = torch.tensor([[1.0, 2.0, 1.0], [0.0, 0.0, 0.9]])
    with torch.no_grad():
        joints, ent = est(occ, hm, center)
    assert joints.shape == (2, 15, 3) and ent.shape == (2, 15)
    assert torch.isfinite(joints).all()
    # joints stay inside their cube
    assert ((joints - center[:, None]).abs() <= 1.0 + 1e-5).all()
    assert (ent >= 0).all() and (ent <= 3 * np.log(G) + 1e-4).all()


def test_single_modality_ignores_the_other_input():
    G = 8
    for modality, other in (("lidar_only", "heatmaps"), ("camera_only", "occupancy")):
        torch.manual_seed(0)
        est = PoseEstimator(PoseModelConfig(name="fast", modality=modality, width=4), CubeConfig(grid=G)).eval()
        torch.nn.init.normal_(est.net.out.weight)  # non-trivial scores
        inputs = {"occupancy": torch.rand(1, 1, G, G, G), "heatmaps": torch.rand(1, 15, G, G, G)}
        a = est(inputs["occupancy"], inputs["heatmaps"], torch.zeros(1, 3))[0]
        inputs[other] = torch.rand_like(inputs[other])
        b = est(inputs["occupancy"], inputs["heatmaps"], torch.zeros(1, 3))[0]
        assert torch.equal(a, b)


def test_config_validation():
    with pytest.raises(ValueError, match="name"):
        PoseModelConfig(name="resnet")
    with pytest.raises(ValueError, match="modality"):
        PoseModelConfig(modality="radar")
    with pytest.raises(ValueError, match="grid"):
        PoseEstimator(PoseModelConfig(), CubeConfig(grid=10))


def test_bench_uses_the_study_cube(tmp_path):
    """The bench's figures are the default model's: its cube is params.yaml's pose.cube (the fast
    model's orientation and LiDAR features) at the bench grid; without params.yaml the defaults."""
    import yaml

    from pipeline.pose.bench import study_cube
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump({"pose": {"cube": {"grid": 32, "lidar_features": "coords", "orient": "facing"}}}))
    cube = study_cube(8, str(p))
    assert (cube.grid, cube.lidar_features, cube.orient) == (8, "coords", "facing")
    assert study_cube(8, str(tmp_path / "none.yaml")) == CubeConfig(grid=8)


def test_bench_reports_every_figure_at_a_tiny_grid():
    from pipeline.pose.bench import run
    out = run(threads=1, paper_steps=1, fast_steps=1, grid=8)
    for k in ("pose_train_speedup_vs_paper_net", "pose_infer_persons_per_s", "pose_train_samples_per_s",
              "pose_train_encode_ms_per_sample"):
        assert out[k] > 0 and np.isfinite(out[k])
    assert out["pose_bench_grid"] == 8


def test_bench_help_prints_usage_without_running(capsys, monkeypatch):
    """`python -m pipeline.pose.bench --help` used to start the whole benchmark (minutes)."""
    import pytest

    from pipeline.pose import bench

    monkeypatch.setattr(bench, "run", lambda *a, **k: pytest.fail("--help ran the benchmark"))
    with pytest.raises(SystemExit) as done:
        bench.main(["--help"])
    assert done.value.code == 0 and "usage: python -m pipeline.pose.bench" in capsys.readouterr().out
    with pytest.raises(SystemExit) as done:
        bench.main(["--grid", "8"])
    assert done.value.code == 2
