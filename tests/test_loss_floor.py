"""pipeline.analysis.loss_floor: the adaptation's label-free terms minimised over the joints
directly (an ideal learner), on hand-made views with known answers."""
import numpy as np
import torch

from pipeline.adapt.losses import AdaptLossConfig
from pipeline.analysis.loss_floor import detection_error, fill_unseen, label_free_loss, minimise
from sim.geometry import Camera
from tests.test_adapt_losses import standing_skeleton


def three_cameras():
    return [Camera.look_at([0, -6, 1.2], [0, 0, 1.0], 640, 480, 500.0),
            Camera.look_at([6, 0, 1.2], [0, 0, 1.0], 640, 480, 500.0, dist=[-0.1, 0.01, 0, 0, 0]),
            Camera.look_at([-4, 4, 2.5], [0, 0, 1.0], 640, 480, 500.0)]


def detections(cams, joints, noise_px=0.0, seed=0):
    rng = np.random.default_rng(seed)
    det = np.ones((len(cams), len(joints), 3))
    for v, c in enumerate(cams):
        det[v, :, :2] = c.project(joints)[0] + rng.normal(0, noise_px, (len(joints), 2)) * (noise_px > 0)
    return det


def test_exact_detections_lead_back_to_the_truth():
    cams, truth = three_cameras(), standing_skeleton()
    det = detections(cams, truth)[None]
    start = truth + np.random.default_rng(1).normal(0, 0.05, truth.shape)
    out = minimise(start[None], [cams], det, AdaptLossConfig(), steps=400)
    assert np.linalg.norm(out[0] - truth, axis=-1).max() < 0.002   # metres
    assert 1000 * np.linalg.norm(start - truth, axis=-1).mean() > 30


def test_noisy_detections_move_the_minimum_off_the_truth_and_below_its_loss():
    cams, truth = three_cameras(), standing_skeleton()
    det = detections(cams, truth, noise_px=4.0, seed=2)
    cfg = AdaptLossConfig()
    out = minimise(truth[None], [cams], det[None], cfg, steps=400)
    err_mm = 1000 * np.linalg.norm(out[0] - truth, axis=-1).mean()
    assert 1 < err_mm < 60
    loss = lambda j: float(label_free_loss(torch.tensor(j[None]), [cams], torch.tensor(det[None]), cfg)["total"][0])  # noqa: E731
    assert loss(out[0]) < loss(truth)


def test_missing_views_and_joints_are_ignored_and_unseen_joints_filled_without_labels():
    cams, truth = three_cameras(), standing_skeleton()
    det = detections(cams, truth)
    det[2, 4:] = np.nan             # joints the view has no detection of
    det[1, :4, 2] = 0.0             # joints missed (score 0): every joint still seen twice
    out = minimise((truth + 0.03)[None], [cams], det[None], AdaptLossConfig(), steps=400)
    assert np.isfinite(out).all() and np.linalg.norm(out[0] - truth, axis=-1).max() < 0.005
    j = truth.copy()
    j[3] = np.nan
    filled = fill_unseen(np.stack([j, np.full_like(j, np.nan)]), np.array([[9.0, 9, 9], [1.0, 2, 3]]))
    np.testing.assert_allclose(filled[0, 3], np.delete(truth, 3, axis=0).mean(0))
    np.testing.assert_array_equal(filled[1], np.tile([1.0, 2, 3], (15, 1)))


def test_detection_error_is_the_pixel_distance_to_the_projected_joints_per_view():
    cams, truth = three_cameras(), standing_skeleton()
    exact = detections(cams, truth)
    assert detection_error(truth[None], [cams], exact[None]) == {"median_px_per_view": [0.0, 0.0, 0.0],
                                                                "mean_views_per_person": 3.0}
    shifted = exact.copy()
    shifted[1, :, 0] += 3.0          # view 1 three pixels off
    shifted[2, :, 2] = 0.0           # view 2 missed the person
    out = detection_error(truth[None], [cams], shifted[None])
    assert out["median_px_per_view"] == [0.0, 3.0, None] and out["mean_views_per_person"] == 2.0
