import numpy as np
import pytest

from sim.avatars import PART_NAMES, AvatarConfig, build_avatars, sample_phenotypes
from sim.motion.retarget import UPRIGHT_FACING_X
from sim.skeleton import COCO17, J15, JOINTS15


@pytest.fixture(scope="module")
def avatars(anny_model):
    return build_avatars(AvatarConfig(child_fraction=0.5), 8, seed=11)


def _tpose(av, heading_x=True):
    n = len(av)
    rot = np.broadcast_to(UPRIGHT_FACING_X, (n, 22, 3, 3))
    pelvis = np.c_[np.zeros((n, 2)), av.pelvis_height]
    return av.pose(rot, pelvis)


def test_phenotypes_span_children_to_adults(avatars):
    statures = _tpose(avatars).vertices[:, :, 2].max(axis=1)
    ages = avatars.phenotypes.age_years
    assert ages.min() < 17 < ages.max()
    assert statures.min() < 1.5 and statures.max() > 1.65
    # Children are shorter than the adults of the same set.
    assert statures[ages < 12].max(initial=0) < statures[ages >= 18].max()


def test_sampling_is_seeded(anny_model):
    cfg = AvatarConfig()
    a, b, c = (sample_phenotypes(cfg, 5, s) for s in (3, 3, 4))
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.shirt, b.shirt)
    assert not np.allclose(a.params, c.params)
    # Default basketball crowd: adults only unless children are asked for.
    assert (sample_phenotypes(AvatarConfig(child_fraction=0.0), 20, 1).age_years >= 18).all()
    women = sample_phenotypes(AvatarConfig(female_fraction=1.0), 6, 2)
    assert women.female.all()
    assert (women.params[:, list(women.labels).index("gender")] > 0.8).all()


def test_config_validation():
    with pytest.raises(ValueError, match="weight_range"):
        AvatarConfig(weight_range=(0.8, 0.2))
    with pytest.raises(ValueError, match="child_fraction"):
        AvatarConfig(child_fraction=1.5)


def test_rest_pose_layout_and_ground(avatars):
    posed = _tpose(avatars)
    V = posed.vertices.shape[1]
    assert posed.vertices.dtype == np.float32 and posed.vertices.shape == (len(avatars), V, 3)
    assert avatars.faces.dtype == np.int32 and avatars.faces.shape[1] == 3
    assert avatars.faces.max() < V
    np.testing.assert_allclose(posed.vertices[:, :, 2].min(axis=1), 0.0, atol=1e-4)
    j = posed.joints15
    # Facing +x: the nose is in front, anatomical left is +y, arms horizontal (T-pose).
    assert (j[:, J15["nose"], 0] > j[:, J15["neck"], 0]).all()
    assert (j[:, J15["l_wrist"], 1] > 0.4).all() and (j[:, J15["r_wrist"], 1] < -0.4).all()
    np.testing.assert_allclose(j[:, J15["l_wrist"], 2], j[:, J15["l_shoulder"], 2], atol=0.02)
    # Head above neck above hips above knees above ankles.
    z = j[..., 2]
    assert (z[:, J15["nose"]] > z[:, J15["neck"]]).all()
    assert (z[:, J15["neck"]] > z[:, J15["mid_hip"]]).all()
    assert (z[:, J15["l_hip"]] > z[:, J15["l_knee"]]).all()
    assert (z[:, J15["l_knee"]] > z[:, J15["l_ankle"]]).all()
    c = posed.coco17
    assert c.shape == (len(avatars), 17, 3)
    assert (c[:, COCO17.index("l_shoulder"), 1] > 0).all()


def test_joints_sit_inside_the_body(avatars):
    import trimesh

    posed = _tpose(avatars)
    for p in range(2):
        mesh = trimesh.Trimesh(posed.vertices[p], avatars.faces, process=False)
        normals = mesh.vertex_normals
        for k, name in enumerate(JOINTS15):
            if name == "nose":
                continue  # a surface landmark by definition
            d = np.linalg.norm(posed.vertices[p] - posed.joints15[p, k], axis=1)
            nearest = np.argsort(d)[:20]
            assert d[nearest[0]] < 0.12, name
            # Inside: the joint lies behind the outward normals of its nearest surface points.
            inward = np.einsum("ij,ij->i", posed.joints15[p, k] - posed.vertices[p][nearest],
                               normals[nearest])
            assert np.median(inward) < 0, name


def test_vertex_parts_from_skinning(avatars):
    part = avatars.vertex_part
    assert part.dtype == np.int16 and part.shape == (avatars.rest_vertices.shape[1],)
    assert set(np.unique(part)) == set(range(len(PART_NAMES)))
    posed = _tpose(avatars)
    v = posed.vertices[0]
    y = {name: v[part == PART_NAMES.index(name), 1].mean() for name in PART_NAMES}
    z = {name: v[part == PART_NAMES.index(name), 2].mean() for name in PART_NAMES}
    assert y["l_hand"] > y["l_forearm"] > y["l_upper_arm"] > 0 > y["r_upper_arm"] > y["r_hand"]
    assert z["head"] > z["torso"] > z["l_thigh"] > z["l_shin"] > z["l_foot"]


def test_colours(avatars):
    vc = avatars.vertex_colors()
    assert vc.shape == (len(avatars), avatars.rest_vertices.shape[1], 3)
    assert vc.min() >= 0 and vc.max() <= 1
    shirts = avatars.phenotypes.shirt
    d = np.linalg.norm(shirts[:, None] - shirts[None], axis=-1) + np.eye(len(shirts))
    assert d.min() > 0.05   # people are told apart in images


def test_pose_rejects_bad_shapes(avatars):
    with pytest.raises(ValueError, match="pose"):
        avatars.pose(np.zeros((2, 22, 3, 3)), np.zeros((3, 3)), indices=[0, 1])
