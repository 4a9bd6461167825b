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


def test_a_camera_with_a_nan_calibration_is_skipped_not_an_svd_failure():
    from pipeline.baselines.dlt import triangulate_points

    joints, cams, det = _setup(4)
    P = np.stack([c.projection_matrix() for c in cams])
    P[2, 0, 0] = np.nan
    est = triangulate_points(P, det[..., :2], det[..., 2])
    assert np.abs(est - joints).max() < 1e-6          # from the three cameras left
    assert np.isnan(triangulate_joints(cams, det, origin=[np.nan, 0.0, 0.0])).all()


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


def test_batched_solve_equals_one_point_at_a_time_on_a_mixed_rig():
    """triangulate_joints solves every joint in one batched SVD and undistorts every view in one
    iteration: on a rig mixing lenses (one with each distortion, one pinhole), with views missing
    per joint, the result is the per-point DLT's with each view undistorted on its own."""
    from pipeline.baselines.dlt import triangulate_dlt, undistort_pixels, undistort_views

    rng = np.random.default_rng(3)
    joints = synthetic_skeleton(rng, root_xy=(0.5, 1.0))
    cams = synthetic_cameras(joints[2] + [1.0, 0.5, 0.0], n_views=4, rng=rng, fx=300.0)
    for c, dist in zip(cams, ([-0.10, 0.094, 0.0, 0.0, -0.017], [0.0] * 5, [-0.3, 0.1, 0.001, 0.002, 0.0],
                              [0.05, 0.0, 0.0, 0.0, 0.0])):
        c.dist = np.asarray(dist, dtype=np.float64)
    det = np.stack([np.concatenate([c.project(joints)[0] + rng.normal(0, 1.0, (15, 2)),
                                    rng.uniform(0.3, 1.0, (15, 1))], 1) for c in cams])
    det[0, 3] = np.nan            # joint 3 missed in view 0
    det[1:, 7, 2] = 0.0           # joint 7 seen in one view only -> NaN
    det[2, 9, 2] = 0.0
    undistorted = undistort_views(cams, det[..., :2])
    for v, c in enumerate(cams):
        np.testing.assert_allclose(undistorted[v], undistort_pixels(c, det[v, :, :2]), atol=1e-9)
    assert np.array_equal(undistorted[1], det[1, :, :2], equal_nan=True)   # the pinhole view as given
    P = np.stack([c.projection_matrix() for c in cams])
    one_by_one = np.stack([triangulate_dlt(P, undistorted[:, j], det[:, j, 2]) for j in range(15)])
    batched = triangulate_joints(cams, det)
    assert np.isnan(batched[7]).all() and np.isnan(one_by_one[7]).all()
    np.testing.assert_allclose(batched, one_by_one, atol=1e-9)
    assert np.nanmax(np.abs(batched - joints)) < 0.1      # 1 px of noise at fx 300, two views for some
