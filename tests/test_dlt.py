import numpy as np

from pipeline.baselines.dlt import triangulate_joints
from pipeline.pose.samples import synthetic_cameras, synthetic_skeleton


def _setup(n_views):
    rng = np.random.default_rng(1)
    joints = synthetic_skeleton(rng, root_xy=(1.0, -2.0))
    cams = synthetic_cameras(joints[2], n_views=n_views, rng=rng)
    det = []
    for c in cams:
        uv, _ = c.project(joints)
        det.append(np.concatenate([uv, np.full((15, 1), 0.8)], 1))
    return joints, cams, np.stack(det)


def test_exact_recovery_from_noiseless_projections():
    for n in (2, 3, 4):
        joints, cams, det = _setup(n)
        est = triangulate_joints(cams, det)
        assert np.abs(est - joints).max() < 1e-6


def test_nan_and_zero_confidence_views_are_skipped():
    joints, cams, det = _setup(4)
    det[0, :5] = np.nan                 # view 0 missed joints 0-4
    det[1, 5:10, 2] = 0.0               # view 1 scores 0 for joints 5-9 ...
    det[1, 5:10, :2] += 300.0           # ... with garbage positions that must not matter
    est = triangulate_joints(cams, det)
    assert np.abs(est - joints).max() < 1e-6


def test_joint_seen_once_is_nan():
    joints, cams, det = _setup(3)
    det[1:, 7] = np.nan
    est = triangulate_joints(cams, det)
    assert np.isnan(est[7]).all()
    assert np.isfinite(np.delete(est, 7, axis=0)).all()


def test_low_confidence_outlier_is_down_weighted():
    joints, cams, det = _setup(4)
    det[0, :, :2] += 15.0
    det[0, :, 2] = 0.05
    low = np.linalg.norm(triangulate_joints(cams, det) - joints, axis=1).mean()
    det[0, :, 2] = 0.8
    high = np.linalg.norm(triangulate_joints(cams, det) - joints, axis=1).mean()
    assert low < high
