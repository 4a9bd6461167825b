"""Test-time augmentation (pipeline.pose.predict): the views' geometry and the mapping back."""
import numpy as np
import pytest
import torch

from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.predict import predict, predict_many, tta_transforms
from pipeline.pose.samples import PersonSample, synthetic_cameras, synthetic_sample
from pipeline.pose.volume import CubeConfig


class OccupancyCentroid(torch.nn.Module):
    """An estimator with exactly known behaviour: every joint is the mean position of the occupied
    nodes (world metres). A point at P then comes back within half a voxel of P in every view, so
    a wrong inverse rotation or shift in the TTA shows up as an error of decimetres."""

    def __init__(self, cube: CubeConfig):
        super().__init__()
        from pipeline.pose.volume import cube_offsets
        self.cube_cfg, self.model_cfg = cube, PoseModelConfig(width=4, modality="lidar_only")
        self.uses_lidar, self.uses_camera = True, False
        self.offsets = torch.from_numpy(cube_offsets(cube).reshape(-1, 3).astype(np.float32))

    def forward(self, occupancy, heatmaps, center):
        w = occupancy.reshape(len(occupancy), -1)
        mean = (w @ self.offsets) / w.sum(1, keepdim=True)
        joints = (mean + center)[:, None, :].expand(-1, self.model_cfg.num_joints, 3)
        return joints, torch.zeros(len(occupancy), self.model_cfg.num_joints)


def test_tta_views_are_spread_and_view_zero_is_the_plain_cube():
    views = tta_transforms(8)
    assert views[0][0] == 0 and not views[0][1].any()
    assert np.allclose(np.diff([a for a, _ in views]), np.pi / 4)
    shifts = np.stack([s for _, s in views])
    assert (shifts >= 0).all() and (shifts < 1).all() and len(np.unique(shifts, axis=0)) == 8
    with pytest.raises(ValueError, match="tta_views"):
        tta_transforms(0)


def test_tta_maps_every_view_back_to_the_world():
    cube = CubeConfig(grid=16)                       # spacing 0.133 m
    est = OccupancyCentroid(cube)
    P = np.array([[1.0 + 0.55, -2.0 + 0.3, 1.0 - 0.4]])
    sample = PersonSample(points=P, center=np.array([1.0, -2.0, 1.0]),
                          cameras=synthetic_cameras([1.0, -2.0, 1.0], n_views=2),
                          det2d=np.full((2, 15, 3), np.nan))
    half_diag = np.sqrt(3) / 2 * cube.spacing
    for n in (1, 3, 8):
        j, _ = predict(est, [sample], tta_views=n)
        assert np.linalg.norm(j[0, 0] - P[0]) <= half_diag + 1e-6, n
    # the views differ (else averaging could not help), and their mean is nearer than the worst one
    singles = []
    from pipeline.pose.predict import _view
    for angle, shift in tta_transforms(8):
        v = _view(sample, angle, shift * cube.spacing)
        jv, _ = predict(est, [v])
        c, s = np.cos(angle), np.sin(angle)
        singles.append((jv[0, 0] - sample.center) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) + sample.center)
    errs = np.linalg.norm(np.stack(singles) - P[0], axis=1)
    assert errs.std() > 0.005
    j8, _ = predict(est, [sample], tta_views=8)
    assert np.allclose(j8[0, 0], np.mean(singles, 0), atol=1e-5)
    assert np.linalg.norm(j8[0, 0] - P[0]) < errs.max()


def test_tta_with_a_real_network_keeps_shapes_and_one_view_equals_plain_prediction():
    from pipeline.pose.estimator import PoseEstimator
    torch.manual_seed(0)
    est = PoseEstimator(PoseModelConfig(width=4), CubeConfig(grid=8)).eval()
    torch.nn.init.normal_(est.net.out.weight)
    samples = [synthetic_sample(3, i, n_points=50) for i in range(3)]
    plain = predict_many({"a": est}, samples, batch_size=2)["a"]
    j4, h4 = predict(est, samples, tta_views=4)
    assert j4.shape == (3, 15, 3) and h4.shape == (3, 15) and np.isfinite(j4).all()
    assert not np.allclose(j4, plain[0])
    j1, h1 = predict(est, samples, batch_size=2, tta_views=1)
    assert np.array_equal(j1, plain[0]) and np.array_equal(h1, plain[1])
    empty = predict(est, [], tta_views=4)
    assert empty[0].shape == (0, 15, 3)


@pytest.mark.parametrize("orient", ["world", "facing"])
def test_the_first_view_of_an_averaged_pass_is_the_one_view_prediction_bit_for_bit(orient):
    """predict_many_views: the evaluations take their one-view figure from the averaged pass's
    first view, so it must be exactly what a one-view pass gives (per model, any mix of inputs)."""
    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.predict import predict_many_views

    torch.manual_seed(0)
    cube = CubeConfig(grid=8, orient=orient)
    ests = {m: PoseEstimator(PoseModelConfig(width=4, modality=m), cube).eval()
            for m in ("fused", "camera_only", "lidar_only")}
    for e in ests.values():
        torch.nn.init.normal_(e.net.out.weight)
    samples = [synthetic_sample(3, i, n_points=50) for i in range(5)]
    averaged, first = predict_many_views(ests, samples, batch_size=2, tta_views=4)
    one = predict_many(ests, samples, batch_size=2)
    again = predict_many(ests, samples, batch_size=2, tta_views=4)
    for m in ests:
        assert np.array_equal(first[m][0], one[m][0]) and np.array_equal(first[m][1], one[m][1])
        assert first[m][1].dtype == one[m][1].dtype == np.float32
        assert np.array_equal(averaged[m][0], again[m][0]) and not np.array_equal(averaged[m][0], one[m][0])


def test_cached_encodings_give_the_same_predictions_and_skip_the_encoding(monkeypatch):
    """predict_many_views(encodings=...): the adaptation's bank refresh keeps the samples' encoded
    inputs between calls; the predictions are bit-identical and later calls encode nothing."""
    import pipeline.pose.predict as predict_module
    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.predict import predict_many_views

    torch.manual_seed(0)
    est = PoseEstimator(PoseModelConfig(width=4), CubeConfig(grid=8, orient="facing")).eval()
    torch.nn.init.normal_(est.net.out.weight)
    samples = [synthetic_sample(3, i, n_points=50) for i in range(5)]
    plain = predict_many({"m": est}, samples, batch_size=2)["m"]
    cache = {}
    first = predict_many_views({"m": est}, samples, batch_size=2, encodings=cache)[0]["m"]
    calls = []
    real = predict_module.encode_batch
    monkeypatch.setattr(predict_module, "encode_batch", lambda *a, **k: calls.append(1) or real(*a, **k))
    with torch.no_grad():
        torch.nn.init.normal_(est.net.out.weight)     # the network moves, the inputs do not
    again = predict_many_views({"m": est}, samples, batch_size=2, encodings=cache)[0]["m"]
    assert not calls and len(cache) == 3    # 5 samples in batches of 2
    fresh = predict_many({"m": est}, samples, batch_size=2)["m"]
    assert len(calls) == 3                  # without the cache: every batch encoded
    assert np.array_equal(first[0], plain[0]) and np.array_equal(first[1], plain[1])
    assert np.array_equal(again[0], fresh[0]) and np.array_equal(again[1], fresh[1])
    assert not np.array_equal(again[0], first[0])
