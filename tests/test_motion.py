import numpy as np
import pytest

from sim.avatars import AvatarConfig, build_avatars
from sim.motion import LIBRARY_ACTIONS, MotionClip, MotionConfig, resample, sample_clip
from sim.motion.joints import SJ
from sim.motion.library import BodyDims, Style, body_pose, library_clip, phase_rate, stride_length
from sim.motion.retarget import retarget_clip
from sim.geometry import rotation_z
from sim.rng import rng_for


@pytest.fixture(scope="module")
def avatars(anny_model):
    return build_avatars(AvatarConfig(child_fraction=0.0), 2, seed=5)


@pytest.fixture(scope="module")
def body(avatars):
    return BodyDims.from_avatars(avatars, 0)


def _posed_pivots(clip, avatars, i=0):
    rt = retarget_clip(clip, avatars, i, ground=False)
    idx = np.full(clip.num_frames, i)
    piv = avatars.pivots(rt.rotations, rt.pelvis, idx)
    return rt, piv, avatars.ground_gap(piv, idx)


@pytest.mark.parametrize("action", LIBRARY_ACTIONS)
def test_every_action_is_valid_and_grounded(action, avatars, body):
    speed = {"walk": 1.3, "run": 3.5, "dribble": 2.0}.get(action, 0.0)
    clip = library_clip(action, 3.0, 20, body, Style(), speed=speed)
    R = clip.rotations
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    _, _, gap = _posed_pivots(clip, avatars)
    # A foot is on the ground, except in the flight phases of runs, jumps and shots.
    assert gap.min() > -0.01
    if action in ("run", "jump", "shoot"):
        assert gap.max() > 0.03
    else:
        assert gap.max() < 0.01


@pytest.mark.parametrize("action,speed", [("walk", 1.3), ("run", 3.5), ("dribble", 1.8)])
def test_no_foot_skating(action, speed, avatars, body):
    fps = 60
    clip = library_clip(action, 3.0, fps, body, Style(), speed=speed)
    _, piv, _ = _posed_pivots(clip, avatars)
    travelled = np.linalg.norm(clip.trans[-1, :2] - clip.trans[0, :2])
    assert travelled == pytest.approx(speed * 3.0, rel=1e-6)
    for name in ("l_ankle", "r_ankle"):
        a = piv[:, SJ[name]]
        planted = a[:, 2] < avatars.foot_clearance[0, 0] + 2e-3
        both = planted[1:] & planted[:-1]
        assert both.sum() > 10
        slide = np.linalg.norm(np.diff(a[:, :2], axis=0), axis=1)[both]
        assert slide.sum() / max(1, both.sum()) * fps < 0.05   # mean planted speed < 5 cm/s
        assert slide.max() < 0.01


def test_gait_law_is_realistic(body):
    steps_per_s = 2 * phase_rate("walk", 1.3, body)
    step = stride_length(1.3, body) / 2
    assert 1.5 < steps_per_s < 2.3 and 0.55 < step < 0.9
    assert 2.4 < 2 * phase_rate("run", 3.5, body) < 3.4
    assert phase_rate("idle", 0.0, body) == 0


def test_styles_vary_and_are_seeded(body):
    a = Style.sample(rng_for(1, "motion_style", 0))
    b = Style.sample(rng_for(1, "motion_style", 0))
    c = Style.sample(rng_for(1, "motion_style", 1))
    assert a == b and a != c
    t = np.linspace(0, 2, 21)
    pa = body_pose("walk", t, t * 0.9, np.full(21, 1.3), body, a)
    pb = body_pose("walk", t, t * 0.9, np.full(21, 1.3), body, b)
    pc = body_pose("walk", t, t * 0.9, np.full(21, 1.3), body, c)
    np.testing.assert_array_equal(pa.rotations, pb.rotations)
    assert np.abs(pa.rotations - pc.rotations).max() > 0.05
    with pytest.raises(ValueError, match="action"):
        body_pose("moonwalk", t, t, t, body, a)


def test_resample_slerp_and_linear():
    fps, T = 30.0, 61
    t = np.arange(T) / fps
    rot = np.broadcast_to(np.eye(3), (T, 22, 3, 3)).copy()
    rot[:, 5] = rotation_z(0.8 * t)                       # constant angular velocity
    trans = np.stack([t * 1.5, np.zeros(T), np.full(T, 0.9)], -1)
    clip = MotionClip(rot, trans, fps)
    out = resample(clip, 10.0)
    assert out.fps == 10.0 and out.num_frames == 21
    t10 = np.arange(21) / 10
    np.testing.assert_allclose(out.rotations[:, 5], rotation_z(0.8 * t10), atol=1e-9)
    np.testing.assert_allclose(out.trans[:, 0], 1.5 * t10, atol=1e-9)
    # Between source frames: slerp keeps rotations proper and at the interpolated angle.
    r, tr = sample_clip(clip, [1.0 / 60])
    np.testing.assert_allclose(r[0, 5], rotation_z(0.8 / 60), atol=1e-9)
    np.testing.assert_allclose(tr[0, 0], 1.5 / 60, atol=1e-12)
    with pytest.raises(ValueError, match="fps"):
        resample(clip, 0)


def test_axis_angle_round_trip():
    from sim.motion.rotations import axis_angle_to_matrix, matrix_to_axis_angle

    aa = np.random.default_rng(0).normal(0, 1.0, (200, 3))
    aa *= np.minimum(1.0, 3.0 / np.linalg.norm(aa, axis=1, keepdims=True))   # angles < pi
    np.testing.assert_allclose(matrix_to_axis_angle(axis_angle_to_matrix(aa)), aa, atol=1e-9)


def test_motion_config_validation():
    assert MotionConfig().source == "library"
    with pytest.raises(ValueError, match="source"):
        MotionConfig(source="bvh")
    with pytest.raises(ValueError, match="amass_files"):
        MotionConfig(source="amass")
    with pytest.raises(ValueError, match="action_weights"):
        MotionConfig(action_weights={"fly": 1.0})
    with pytest.raises(ValueError, match="walk_speed"):
        MotionConfig(walk_speed=(2.0, 1.0))


@pytest.mark.parametrize("action,t", [("squat", 1.5), ("run", 0.3), ("shoot", 0.6)])
def test_joints_stay_inside_deformed_body(action, t, avatars, body):
    import trimesh

    from sim.skeleton import JOINTS15

    clip = library_clip(action, 2.0, 10, body, Style(), speed=3.5 if action == "run" else 0.0)
    rt = retarget_clip(clip, avatars, 0)
    f = int(t * 10)
    posed = avatars.pose(rt.rotations[f:f + 1], rt.pelvis[f:f + 1], np.array([0]))
    verts, joints = posed.vertices[0], posed.joints15[0]
    normals = trimesh.Trimesh(verts, avatars.faces, process=False).vertex_normals
    for k, name in enumerate(JOINTS15):
        if name == "nose":
            continue
        d = np.linalg.norm(verts - joints[k], axis=1)
        nearest = np.argsort(d)[:20]
        assert d[nearest[0]] < 0.12, name
        assert np.median(np.einsum("ij,ij->i", joints[k] - verts[nearest], normals[nearest])) < 0


@pytest.mark.parametrize("action", LIBRARY_ACTIONS)
def test_batched_people_equal_single_people(action, avatars):
    """Scenes pose everyone doing one action in one call: rows = people."""
    from sim.motion.library import stack_bodies, stack_styles

    bodies = [BodyDims.from_avatars(avatars, i) for i in range(2)]
    styles = [Style(right_handed=True), Style(arm_swing=1.2, right_handed=False, lean=0.05)]
    t, ph, v = np.array([0.4, 1.9]), np.array([0.2, 1.65]), np.array([1.1, 3.2])
    plant = np.full((2, 2, 2), np.nan)
    plant[1, 0] = (0.05, 0.2)
    both = body_pose(action, t, ph, v, stack_bodies(bodies), stack_styles(styles), plant=plant)
    for i in range(2):
        one = body_pose(action, t[i:i + 1], ph[i:i + 1], v[i:i + 1], bodies[i], styles[i],
                        plant=plant[i:i + 1])
        np.testing.assert_allclose(both.rotations[i], one.rotations[0], atol=1e-12)
        np.testing.assert_allclose(both.offset[i], one.offset[0], atol=1e-12)


@pytest.mark.parametrize("action", LIBRARY_ACTIONS)
def test_pelvis_stays_near_the_path_point(action, avatars, body):
    """The scene's spacing guarantee relies on this bound (sim.scene._MAX_POSE_OFFSET)."""
    from sim.scene import _MAX_POSE_OFFSET
    from sim.skeleton import J15

    speed = {"walk": 1.3, "run": 3.5, "dribble": 2.0}.get(action, 0.0)
    clip = library_clip(action, 3.0, 10, body, Style(lean=0.06, step_width=0.05), speed=speed)
    rt = retarget_clip(clip, avatars, 0, ground=False)
    j = avatars.pose(rt.rotations, rt.pelvis, np.zeros(clip.num_frames, int)).joints15
    t = np.arange(clip.num_frames) / 10
    path = np.stack([speed * t, np.zeros_like(t)], -1)
    assert np.linalg.norm(j[:, J15["mid_hip"], :2] - path, axis=1).max() <= _MAX_POSE_OFFSET
