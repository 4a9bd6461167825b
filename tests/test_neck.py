"""One neck for the whole project: the midpoint of the two shoulder joints (docs/dataset.md)."""
import numpy as np
import torch

from sim.skeleton import J15, neck_from_shoulders


def _random_poses(av, seed=0):
    """Posed avatars in random joint rotations (not the symmetric rest pose)."""
    from scipy.spatial.transform import Rotation

    from sim.motion.retarget import UPRIGHT_FACING_X

    n = len(av)
    rng = np.random.default_rng(seed)
    rot = np.broadcast_to(UPRIGHT_FACING_X, (n, 22, 3, 3)).copy()
    small = Rotation.from_rotvec(rng.normal(0, 0.3, (n * 21, 3))).as_matrix().reshape(n, 21, 3, 3)
    rot[:, 1:] = small @ rot[:, 1:]
    pelvis = np.c_[np.zeros((n, 2)), av.pelvis_height]
    return av.pose(rot, pelvis)


def test_simulated_neck_is_the_shoulder_midpoint_and_the_forward_prior_is_defined(anny_model):
    from pipeline.adapt.losses import forward_direction
    from sim.avatars import AvatarConfig, build_avatars

    av = build_avatars(AvatarConfig(child_fraction=0.5), 4, seed=3)
    j = _random_poses(av).joints15
    mid = (j[:, J15["l_shoulder"]] + j[:, J15["r_shoulder"]]) / 2
    np.testing.assert_allclose(j[:, J15["neck"]], mid, atol=1e-6)
    # the adaptation prior's forward = cross(neck -> mid_hip, neck -> l_shoulder) stays well defined
    # with the neck on the shoulder line (the two vectors are far from parallel)
    a = j[:, J15["mid_hip"]] - j[:, J15["neck"]]
    b = j[:, J15["l_shoulder"]] - j[:, J15["neck"]]
    sin = np.linalg.norm(np.cross(a, b), axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    assert (sin > 0.5).all()
    f = forward_direction(torch.from_numpy(j.astype(np.float64))).numpy()
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-6)
    # the body faces +x before the random rotations: forward and nose agree
    assert (np.einsum("ij,ij->i", f, j[:, J15["nose"]] - j[:, J15["neck"]]) > 0).all()


def test_estimator_mapping_and_synthetic_skeleton_use_the_same_neck():
    from pipeline.pose.samples import synthetic_skeleton
    from pipeline.pose2d.estimator import landmarks_to_15

    lm = np.random.default_rng(1).uniform(0, 500, (39, 3))
    kp = landmarks_to_15(lm)
    np.testing.assert_allclose(kp[J15["neck"], :2], neck_from_shoulders(kp[:, :2]))
    j = synthetic_skeleton(np.random.default_rng(2))
    np.testing.assert_allclose(j[J15["neck"]], neck_from_shoulders(j), atol=1e-12)
