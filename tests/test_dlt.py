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


def test_distorted_rig_with_exact_2d_is_recovered_below_a_millimetre():
    # the basketball rig's lens, and a stronger one with tangential terms
    for dist in ([-0.10, 0.094, 0.0, 0.0, -0.017], [-0.3, 0.1, 0.001, 0.002, 0.0]):
        rng = np.random.default_rng(2)
        joints = synthetic_skeleton(rng, root_xy=(1.0, -2.0))
        # a wide lens aimed 2.5 m beside the person: the joints sit far from the image centre
        cams = synthetic_cameras(joints[2] + [2.0, 1.5, 0.0], n_views=4, rng=rng, fx=200.0)
        det = []
        for c in cams:
            c.dist = np.asarray(dist, dtype=np.float64)
            uv, _ = c.project(joints)
            assert c.in_image(uv).all()
            det.append(np.concatenate([uv, np.full((15, 1), 0.8)], 1))
        det = np.stack(det)
        est = triangulate_joints(cams, det)
        assert np.abs(est - joints).max() < 1e-3
        # the distorted pixels were not pinhole pixels: without undistortion the error is large
        from pipeline.baselines.dlt import triangulate_dlt
        P = np.stack([c.projection_matrix() for c in cams])
        naive = np.stack([triangulate_dlt(P, det[:, j, :2], det[:, j, 2]) for j in range(15)])
        assert np.abs(naive - joints).max() > 5e-3
