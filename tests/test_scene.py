import numpy as np
import pytest

from sim.avatars import PART_NAMES, AvatarConfig
from sim.motion import LIBRARY_ACTIONS, MotionConfig
from sim.scene import SceneConfig, SceneFrame, SceneSequence, StaticMesh, build_props
from sim.skeleton import J15

CROWD = dict(num_people=8, num_frames=40, xmin=-3.0, xmax=3.0, ymin=-3.0, ymax=3.0)
BUSY = MotionConfig(action_weights={"walk": 2.0, "run": 1.0, "dribble": 1.0, "defend": 0.5,
                                    "jump": 0.5, "squat": 0.3})


@pytest.fixture(scope="module")
def crowd(anny_model):
    return SceneSequence(SceneConfig(**CROWD), AvatarConfig(), BUSY, seed=4)


@pytest.fixture(scope="module")
def frames(crowd):
    return [crowd.frame(i) for i in range(crowd.num_frames)]


def test_frame_contract(crowd, frames):
    f = frames[3]
    assert isinstance(f, SceneFrame) and f.index == 3 and f.time == pytest.approx(0.3)
    P, V = 8, f.vertices.shape[1]
    assert f.person_ids.dtype == np.int64 and list(f.person_ids) == list(range(P))
    assert f.vertices.shape == (P, V, 3) and f.vertices.dtype == np.float32
    assert f.faces.dtype == np.int32 and f.faces.max() < V
    assert f.vertex_part.shape == (V,) and f.vertex_part.dtype == np.int16
    assert f.vertex_part.max() < len(PART_NAMES)
    assert f.joints15.shape == (P, 15, 3) and f.joints15.dtype == np.float32
    assert f.coco17.shape == (P, 17, 3) and f.coco17.dtype == np.float32
    assert f.colors.shape == (P, 3) and f.colors.dtype == np.float32
    assert len(f.actions) == P and set(f.actions) <= set(LIBRARY_ACTIONS)
    assert f.props[0].name == "ground" and isinstance(f.props[0], StaticMesh)
    assert crowd.vertex_colors.shape == (P, V, 3)


def test_people_stay_in_bounds_and_apart(crowd, frames):
    cfg = crowd.cfg
    for f in frames:
        c = f.joints15[:, J15["mid_hip"], :2]
        assert (c[:, 0] >= cfg.xmin).all() and (c[:, 0] <= cfg.xmax).all()
        assert (c[:, 1] >= cfg.ymin).all() and (c[:, 1] <= cfg.ymax).all()
        d = np.linalg.norm(c[:, None] - c[None], axis=-1) + np.eye(len(c)) * 1e9
        assert d.min() >= cfg.min_distance
    # And they do move about (not a frozen crowd).
    travel = np.linalg.norm(frames[-1].joints15[:, 2, :2] - frames[0].joints15[:, 2, :2], axis=1)
    assert (travel > 0.5).sum() >= 3


def test_feet_near_the_ground(frames):
    lowest = np.stack([f.vertices[:, :, 2].min(axis=1) for f in frames])   # (T, P)
    assert lowest.min() > -0.03
    assert np.median(lowest) < 0.01
    assert lowest.max() < 0.5          # even mid-jump


def test_frames_are_pure_functions_of_config_seed_index(crowd, frames, anny_model):
    again = crowd.frame(17)
    np.testing.assert_array_equal(again.vertices, frames[17].vertices)
    other = SceneSequence(SceneConfig(**CROWD), AvatarConfig(), BUSY, seed=4)
    late_first = other.frame(35)
    np.testing.assert_array_equal(late_first.joints15, frames[35].joints15)
    np.testing.assert_array_equal(other.frame(17).vertices, frames[17].vertices)
    assert other.frame(17).actions == frames[17].actions
    different = SceneSequence(SceneConfig(**CROWD), AvatarConfig(), BUSY, seed=5)
    assert not np.allclose(different.frame(17).joints15, frames[17].joints15)


def test_out_of_range_frame_is_rejected(crowd):
    for i in (-1, crowd.num_frames):
        with pytest.raises(ValueError, match="frame index"):
            crowd.frame(i)


def test_actions_vary(crowd):
    used = {crowd.actions[a] for a in np.unique(crowd.plan.action)}
    assert len(used) >= 4


def test_props():
    cfg = SceneConfig(props=["hoop", "benches", "walls"])
    props = {p.name: p for p in build_props(cfg)}
    assert "ground" in props and props["ground"].vertices[:, 2].max() == 0
    rim = props["hoop_rim_0"].vertices
    assert rim[:, 2].mean() == pytest.approx(3.05, abs=0.01)
    assert props["hoop_board_0"].vertices[:, 2].min() == pytest.approx(2.9, abs=1e-4)
    for p in props.values():
        assert p.vertices.dtype == np.float32 and p.faces.dtype == np.int32
        assert p.color.shape == (3,)
    assert sum(n.startswith("wall") for n in props) == 4
    assert [p.name for p in build_props(SceneConfig(props=["none"]))] == ["ground"]


def test_config_validation(anny_model):
    with pytest.raises(ValueError, match="props"):
        SceneConfig(props=["trampoline"])
    with pytest.raises(ValueError, match="fps"):
        SceneConfig(fps=0)
    with pytest.raises(ValueError, match="num_people"):
        SceneSequence(SceneConfig(num_people=40, xmin=-1, xmax=1, ymin=-1, ymax=1, num_frames=2))


def test_amass_source_scene(tmp_path, crowd):
    """An AMASS walk (here the library's walk exported as an SMPL+H npz) plays with its own root
    motion, inside the bounds and apart."""
    from sim.motion.library import Style, library_clip
    from sim.motion.rotations import matrix_to_axis_angle

    clip = library_clip("walk", 4.0, 30, crowd.bodies[0], Style(), speed=1.3)
    poses = np.zeros((clip.num_frames, 156))
    poses[:, :66] = matrix_to_axis_angle(clip.rotations).reshape(-1, 66)
    trans = clip.trans + [0, 0, 0.93 - crowd.bodies[0].pelvis_height]
    np.savez(tmp_path / "walk.npz", poses=poses, trans=trans, mocap_framerate=30.0)
    cfg = SceneConfig(num_people=3, num_frames=40, xmin=-4, xmax=4, ymin=-4, ymax=4)
    seq = SceneSequence(cfg, motion_cfg=MotionConfig(source="amass",
                                                     amass_files=[str(tmp_path / "walk.npz")]),
                        seed=1)
    frames = [seq.frame(i) for i in range(0, 40, 3)]
    assert all(a == "amass:walk.npz" for a in frames[0].actions)
    for f in frames:
        c = f.joints15[:, J15["mid_hip"], :2]
        assert (np.abs(c) <= 4).all()
        d = np.linalg.norm(c[:, None] - c[None], axis=-1) + np.eye(3) * 1e9
        assert d.min() >= cfg.min_distance
        np.testing.assert_allclose(f.vertices[:, :, 2].min(axis=1), 0.0, atol=0.03)
    travel = np.linalg.norm(seq.plan.xy[:, -1] - seq.plan.xy[:, 0], axis=1)
    assert (travel > 1.0).sum() >= 2


def test_empty_scene_has_props_only(anny_model):
    f = SceneSequence(SceneConfig(num_people=0, num_frames=2)).frame(1)
    assert f.vertices.shape[0] == 0 and f.joints15.shape == (0, 15, 3) and f.actions == []
    assert f.props[0].name == "ground"


def test_planted_feet_do_not_skate(crowd, frames):
    """Walking feet stay where they touched down, also while the path turns or slows."""
    slides = []
    clear = crowd.avatars.foot_clearance[:, 0]
    for a, b in zip(frames[:-1], frames[1:]):
        for p in range(len(a.person_ids)):
            if a.actions[p] != "walk" or b.actions[p] != "walk":
                continue
            for k in (J15["l_ankle"], J15["r_ankle"]):
                if a.joints15[p, k, 2] < clear[p] + 0.005 and b.joints15[p, k, 2] < clear[p] + 0.005:
                    slides.append(np.linalg.norm(b.joints15[p, k, :2] - a.joints15[p, k, :2]))
    assert len(slides) > 20
    assert np.percentile(slides, 90) < 0.005    # metres per 0.1 s frame
    assert np.mean(slides) < 0.01
