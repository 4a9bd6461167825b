"""The adaptation loss terms on hand-made cases with known values (pipeline.adapt.losses)."""
import math

import numpy as np
import pytest
import torch

from pipeline.adapt.losses import (AdaptLossConfig, adaptation_loss, entropy_threshold, forward_direction,
                                   loss_2d, loss_3d, loss_prior, prior_terms, project_views)
from pipeline.pose.softargmax import max_entropy, soft_argmax
from sim.geometry import Camera
from sim.skeleton import J15


def standing_skeleton() -> np.ndarray:
    """Facing +x (left = +y), every bone in [0.05, 0.7] m, left/right symmetric, knees bent
    forward, nose in front of the neck."""
    j = np.zeros((15, 3))
    j[J15["neck"]] = [0, 0, 1.5]
    j[J15["nose"]] = [0.1, 0, 1.7]
    j[J15["mid_hip"]] = [0, 0, 1.0]
    for side, s in (("l", 1), ("r", -1)):
        j[J15[f"{side}_shoulder"]] = [0, 0.2 * s, 1.5]
        j[J15[f"{side}_elbow"]] = [0, 0.2 * s, 1.2]
        j[J15[f"{side}_wrist"]] = [0, 0.2 * s, 0.95]
        j[J15[f"{side}_hip"]] = [0, 0.1 * s, 1.0]
        j[J15[f"{side}_knee"]] = [0.05, 0.1 * s, 0.55]
        j[J15[f"{side}_ankle"]] = [0, 0.1 * s, 0.1]
    return j


def T(x):
    return torch.tensor(np.asarray(x), dtype=torch.float64)


def two_cameras():
    return [Camera.look_at([0, -6, 1.2], [0, 0, 1.0], 640, 480, 500.0),
            Camera.look_at([6, 0, 1.2], [0, 0, 1.0], 640, 480, 500.0, dist=[-0.1, 0.01, 0, 0, 0])]


def test_l2d_known_value_missing_joints_ignored():
    j = standing_skeleton()
    cams = two_cameras()
    det = np.zeros((2, 15, 3))
    for v, c in enumerate(cams):
        uv, _ = c.project(j)
        det[v, :, :2] = uv + [3.0, 4.0]          # 5 px off every joint
        det[v, :, 2] = 0.5
    det[0, 3] = [np.nan, np.nan, 0.0]            # missed joint
    det[1, 5, 2] = 0.0                           # score 0: ignored although finite
    val = loss_2d(T(j)[None], [cams], T(det)[None])
    assert val.shape == (1,)
    assert float(val) == pytest.approx((14 + 14) * 0.5 * 5.0, rel=1e-6)


def test_projection_matches_camera_model_with_distortion():
    j = standing_skeleton()
    cams = two_cameras()
    uv = project_views(T(j)[None], [cams])[0].numpy()
    for v, c in enumerate(cams):
        np.testing.assert_allclose(uv[v], c.project(j)[0], atol=1e-9)


def test_l2d_perfect_match_is_zero_and_behind_camera_is_ignored():
    j = standing_skeleton()
    cams = [Camera.look_at([0, -6, 1.2], [0, 0, 1.0], 640, 480, 500.0),
            Camera.look_at([0, 6, 1.2], [0, 12, 1.0], 640, 480, 500.0)]   # looks away: joints behind it
    det = np.zeros((2, 15, 3))
    det[0, :, :2] = cams[0].project(j)[0]
    det[0, :, 2] = 0.9
    det[1, :, :2] = 100.0
    det[1, :, 2] = 0.9
    x = T(j)[None].requires_grad_(True)
    val = loss_2d(x, [cams], T(det)[None])
    assert float(val.detach()) == pytest.approx(0.0, abs=1e-4)
    val.backward()
    assert torch.isfinite(x.grad).all()


def test_l3d_known_value():
    j = standing_skeleton()
    pseudo = j + [0.3, 0.4, 0.0]
    assert float(loss_3d(T(j)[None], T(pseudo)[None])) == pytest.approx(15 * 0.5, rel=1e-6)


def test_forward_direction_and_prior_zero_on_a_plausible_pose():
    j = standing_skeleton()
    np.testing.assert_allclose(forward_direction(T(j)[None])[0].numpy(), [1, 0, 0], atol=1e-12)
    t = prior_terms(T(j)[None])
    for k in ("length", "symmetry", "angle"):
        assert float(t[k]) == pytest.approx(0.0, abs=1e-12), k


def test_prior_known_values():
    j = standing_skeleton()
    j[J15["l_ankle"]] = j[J15["l_knee"]] + [0.0, 0.0, -0.8]      # shin 0.8 m: 0.1 over the maximum
    t = prior_terms(T(j)[None])
    shin_r = np.linalg.norm(j[J15["r_ankle"]] - j[J15["r_knee"]])
    assert float(t["length"]) == pytest.approx(0.1, abs=1e-9)
    assert float(t["symmetry"]) == pytest.approx(0.8 - shin_r, abs=1e-9)
    j = standing_skeleton()
    j[J15["r_knee"], 0] = -0.05                                   # right knee bent backwards
    j[J15["nose"], 0] = -0.1                                      # nose behind the neck
    t = prior_terms(T(j)[None])
    head = np.array([-0.1, 0, 0.2]) / np.linalg.norm([-0.1, 0, 0.2])
    assert float(t["angle"]) == pytest.approx(1.0 - head[0], abs=1e-9)  # knee 1 + nose -<head, f>
    j = standing_skeleton()
    j[J15["l_wrist"]] = j[J15["l_elbow"]] + [0, 0, -0.01]         # forearm 1 cm: 4 cm under the minimum
    t = prior_terms(T(j)[None], bone_min=0.05)
    assert float(t["length"]) == pytest.approx(0.04, abs=1e-9)
    assert float(loss_prior(T(j)[None])) == pytest.approx(float(t["length"] + t["symmetry"] + t["angle"]))


def test_entropy_threshold_scales_with_log_grid():
    assert entropy_threshold(6.0, 64) == pytest.approx(6.0)
    assert entropy_threshold(6.0, 32) == pytest.approx(5.0)
    assert entropy_threshold(6.0, 16) == pytest.approx(4.0)
    # the same fraction of the maximum entropy ln(G^3) at every grid
    for g in (8, 16, 32, 48, 64, 128):
        assert entropy_threshold(6.0, g) / max_entropy(g) == pytest.approx(6.0 / (3 * math.log(64)))
    # and a flat volume reaches ln(G^3) through the real read-out
    g = 8
    grid = torch.zeros(g, g, g, 3)
    _, h = soft_argmax(torch.zeros(1, 1, g, g, g), grid)
    assert float(h) == pytest.approx(max_entropy(g), rel=1e-5)
    with pytest.raises(ValueError):
        entropy_threshold(6.0, 1)


def test_entropy_gate_keeps_only_confident_labels():
    j = np.stack([standing_skeleton(), standing_skeleton() + [1.0, 0, 0]])
    pseudo = j + [0.3, 0.4, 0.0]                  # every label 7.5 m of summed error away
    cams = two_cameras()
    det = np.zeros((2, 2, 15, 3))
    cfg = AdaptLossConfig()
    # grid 32: lambda 6 -> 5.0 nats; the first label (4.9) passes, the second (5.1) does not
    _, parts = adaptation_loss(T(j), [cams, cams], T(det), T(pseudo), T([4.9, 5.1]), cfg, 32, terms=("3d",))
    assert parts["gated"] == 1 and parts["l3d"] == pytest.approx(7.5)
    # at grid 64 the same entropies both pass (lambda 6)
    _, parts = adaptation_loss(T(j), [cams, cams], T(det), T(pseudo), T([4.9, 5.1]), cfg, 64, terms=("3d",))
    assert parts["gated"] == 2
    # no label yet (NaN entropy) or all above lambda: L3D contributes nothing
    total, parts = adaptation_loss(T(j), [cams, cams], T(det), T(pseudo), T([np.nan, 9.0]), cfg, 32,
                                   terms=("3d",))
    assert parts["gated"] == 0 and float(total) == 0.0
    # the smaller lambda, the fewer labels
    _, parts = adaptation_loss(T(j), [cams, cams], T(det), T(pseudo), T([4.9, 5.1]),
                               AdaptLossConfig(entropy_lambda=5.0), 32, terms=("3d",))
    assert parts["gated"] == 0


def test_total_weights_and_gradients_reach_the_network():
    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.volume import CubeConfig

    torch.manual_seed(0)
    est = PoseEstimator(PoseModelConfig(width=4), CubeConfig(grid=16))
    cams = two_cameras()
    j = standing_skeleton()
    det = np.stack([np.concatenate([c.project(j)[0] + 2.0, np.full((15, 1), 0.8)], 1) for c in cams])
    G = 16
    joints, ent = est(torch.rand(2, 1, G, G, G), torch.rand(2, 15, G, G, G), torch.tensor([[0, 0, 1.0]] * 2))
    cfg = AdaptLossConfig()
    pseudo = torch.from_numpy(np.stack([j, j])).float()
    total, parts = adaptation_loss(joints, [cams, cams], torch.from_numpy(np.stack([det, det])).float(),
                                   pseudo, torch.tensor([0.0, 0.0]), cfg, G)
    expected = cfg.w2d * parts["l2d"] + cfg.w3d * parts["l3d"] + cfg.wprior * parts["lprior"]
    assert parts["total"] == pytest.approx(expected, rel=1e-5)
    total.backward()
    grads = [p.grad for p in est.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0
    with pytest.raises(ValueError, match="terms"):
        adaptation_loss(joints, [cams, cams], torch.zeros(2, 2, 15, 3), None, None, cfg, G, terms=("3x",))


def test_config_validation_names_the_key():
    with pytest.raises(ValueError, match="entropy_lambda"):
        AdaptLossConfig(entropy_lambda=0)
    with pytest.raises(ValueError, match="bone_min"):
        AdaptLossConfig(bone_min=0.8)
    with pytest.raises(ValueError, match="w2d"):
        AdaptLossConfig(w2d=-1)
