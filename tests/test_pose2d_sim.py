"""The 2D estimator on a simulated dataset's rendered images (tiny session dataset)."""
import numpy as np

from tests.simdata import tiny_dataset  # noqa: F401  (session fixture: a tiny simulated dataset)


def test_estimator_on_rendered_frames_returns_full_resolution_poses_per_person_and_view(tiny_dataset):  # noqa: F811
    from sim.dataset import SimDataset
    from pipeline.pose2d.sim_eval import evaluate, label_poses
    from pipeline.pose2d.source import det2d_for_sim, estimate_sim_frame
    from pipeline.pose2d import BlazePoseEstimator

    ds = SimDataset(tiny_dataset)
    fr = ds.frame(0, labels=True)
    est = BlazePoseEstimator(num_threads=1, passes=1)
    provided, notes = det2d_for_sim(fr, "auto", est)
    assert provided is fr.det2d and notes == [""] * len(fr.person_ids)   # simulated det2d exist: kept
    res = estimate_sim_frame(est, fr)
    P, V = len(fr.person_ids), ds.num_views
    assert res.det2d.shape == (P, V, 15, 3) and len(res.status) == P and all(len(s) == V for s in res.status)
    assert all(s for row in res.status for s in row)                      # every view accounted for
    kept = np.nan_to_num(res.det2d[..., 2]) > 0
    assert kept.any(-1).sum() >= P * V // 2
    # kept keypoints are full-resolution pixels, near the person's labelled projection
    ref = label_poses(fr)
    for p, v in zip(*np.nonzero(kept.any(-1))):
        lo, hi = np.nanmin(ref[p, v, :, :2], 0), np.nanmax(ref[p, v, :, :2], 0)
        centre = np.nanmedian(res.det2d[p, v, kept[p, v], :2], 0)
        assert (centre > lo - (hi - lo)).all() and (centre < hi + (hi - lo)).all()
    figures = evaluate(ds, [0], est)
    assert 0 <= figures["pose2d_pck10_vs_labels"] <= 1 and figures["pose2d_views_compared"] > 0
    assert figures["pose2d_noise_model_pck10_vs_labels"] > 0.5
