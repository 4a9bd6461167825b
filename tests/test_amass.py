import numpy as np
import pytest

from sim.avatars import AvatarConfig, build_avatars
from sim.motion import load_amass, resample
from sim.motion.joints import SJ
from sim.motion.retarget import UPRIGHT_FACING_X, retarget_clip
from sim.geometry import rotation_z
from sim.skeleton import J15

UPRIGHT_AA = np.array([np.pi / 2, 0.0, 0.0])   # AMASS root of a person standing up (y-up -> z-up)


@pytest.fixture(scope="module")
def avatars(anny_model):
    return build_avatars(AvatarConfig(child_fraction=0.0), 1, seed=2)


def _smplh(path, T=5, fps=60.0, joint_aa=None, trans=None):
    poses = np.zeros((T, 156))
    poses[:, :3] = UPRIGHT_AA
    for j, aa in (joint_aa or {}).items():
        poses[:, 3 * SJ[j]:3 * SJ[j] + 3] = aa
    trans = np.tile([0.3, -0.2, 0.93], (T, 1)) if trans is None else trans
    np.savez(path, poses=poses, trans=trans, betas=np.zeros(16), gender="neutral",
             mocap_framerate=fps)
    return path


def _joints(clip, avatars, **kw):
    rt = retarget_clip(clip, avatars, 0, **kw)
    idx = np.zeros(clip.num_frames, int)
    return avatars.pose(rt.rotations, rt.pelvis, idx).joints15, rt


def _angle(j, a, b, c):
    u, v = j[..., b, :] - j[..., a, :], j[..., c, :] - j[..., b, :]
    cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_rest_pose_matches_anny_tpose(tmp_path, avatars):
    clip = load_amass(_smplh(tmp_path / "rest.npz"))
    assert clip.fps == 60.0 and clip.num_frames == 5
    j, _ = _joints(clip, avatars)
    # AMASS upright root faces -y; the avatar's own T-pose faces +x: same layout up to that yaw.
    ref = avatars.pose(UPRIGHT_FACING_X[None].repeat(22, 0)[None],
                       np.array([[0, 0, avatars.pelvis_height[0]]])).joints15[0]
    rel = (j[0] - j[0, J15["mid_hip"]]) @ rotation_z(np.pi / 2).T
    np.testing.assert_allclose(rel, ref - ref[J15["mid_hip"]], atol=1e-4)
    # Arms horizontal and sideways, legs straight down, feet on the ground.
    assert abs(j[0, J15["l_wrist"], 2] - j[0, J15["l_shoulder"], 2]) < 0.01
    assert j[0, J15["l_wrist"], 0] > 0.4          # facing -y: the left hand is on +x
    assert _angle(j[0], J15["l_hip"], J15["l_knee"], J15["l_ankle"]) < 2
    assert 0.03 < j[0, J15["l_ankle"], 2] < 0.15


@pytest.mark.parametrize("joint,aa,chain", [
    ("l_knee", (np.pi / 2, 0, 0), ("l_hip", "l_knee", "l_ankle")),
    ("r_knee", (np.pi / 2, 0, 0), ("r_hip", "r_knee", "r_ankle")),
    ("l_elbow", (0, -np.pi / 2, 0), ("l_shoulder", "l_elbow", "l_wrist")),
    ("r_elbow", (0, np.pi / 2, 0), ("r_shoulder", "r_elbow", "r_wrist")),
])
def test_ninety_degree_bend(tmp_path, avatars, joint, aa, chain):
    clip = load_amass(_smplh(tmp_path / "bend.npz", joint_aa={joint: np.array(aa)}))
    j, _ = _joints(clip, avatars, ground=False)
    assert _angle(j[0], *(J15[c] for c in chain)) == pytest.approx(90.0, abs=1.0)
    if "knee" in joint:   # the shin folds backwards (the body faces -y, so back is +y)
        assert j[0, J15[chain[2]], 1] - j[0, J15[chain[1]], 1] > 0.3
    else:                 # the forearm folds forwards (-y)
        assert j[0, J15[chain[2]], 1] - j[0, J15[chain[1]], 1] < -0.2


def test_root_translation_moves_joints(tmp_path, avatars):
    T = 4
    trans = np.tile([0.0, 0.0, 0.93], (T, 1)) + np.arange(T)[:, None] * [0.5, -0.25, 0.1]
    clip = load_amass(_smplh(tmp_path / "move.npz", T=T, trans=trans))
    j, rt = _joints(clip, avatars, translation_scale=1.0)
    np.testing.assert_allclose(j - j[:1], np.broadcast_to((trans - trans[:1])[:, None], j.shape),
                               atol=1e-5)
    # By default strides are scaled to the avatar's size.
    _, rt2 = _joints(clip, avatars)
    assert rt2.scale == pytest.approx(avatars.pelvis_height[0] / 0.93)


def test_smplx_layout_equals_smplh(tmp_path, avatars):
    rng = np.random.default_rng(0)
    T = 6
    aa = rng.normal(0, 0.3, (T, 22, 3))
    aa[:, 0] = UPRIGHT_AA
    trans = np.tile([0.0, 0.0, 0.93], (T, 1))
    poses = np.zeros((T, 156))
    poses[:, :66] = aa.reshape(T, 66)
    np.savez(tmp_path / "h.npz", poses=poses, trans=trans, mocap_framerate=30.0)
    np.savez(tmp_path / "x.npz", root_orient=aa[:, 0], pose_body=aa[:, 1:].reshape(T, 63),
             pose_hand=np.zeros((T, 90)), trans=trans, mocap_frame_rate=30.0)
    h, x = load_amass(tmp_path / "h.npz"), load_amass(tmp_path / "x.npz")
    np.testing.assert_allclose(h.rotations, x.rotations, atol=1e-12)
    assert x.fps == 30.0
    r = resample(h, 10.0)
    assert r.num_frames == 2 and r.fps == 10.0


@pytest.mark.parametrize("content,key", [
    ({"trans": np.zeros((3, 3)), "mocap_framerate": 30.0}, "poses"),
    ({"poses": np.zeros((3, 156)), "mocap_framerate": 30.0}, "trans"),
    ({"poses": np.zeros((3, 156)), "trans": np.zeros((3, 3))}, "mocap_framerate"),
    ({"poses": np.zeros((3, 40)), "trans": np.zeros((3, 3)), "mocap_framerate": 30.0}, "poses"),
    ({"poses": np.zeros((3, 156)), "trans": np.zeros((4, 3)), "mocap_framerate": 30.0}, "trans"),
    ({"root_orient": np.zeros((3, 3)), "pose_body": np.zeros((3, 60)), "trans": np.zeros((3, 3)),
      "mocap_frame_rate": 30.0}, "pose_body"),
    ({"poses": np.zeros((3, 156)), "trans": np.zeros((3, 3)), "mocap_framerate": -1.0},
     "mocap_framerate"),
])
def test_bad_files_name_file_and_key(tmp_path, content, key):
    path = tmp_path / "bad.npz"
    np.savez(path, **content)
    with pytest.raises(ValueError) as err:
        load_amass(path)
    msg = str(err.value)
    assert "bad.npz" in msg and key in msg and "\n" not in msg


def test_unreadable_file(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_text("not an npz")
    with pytest.raises(ValueError, match="junk.npz"):
        load_amass(path)
