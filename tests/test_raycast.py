import numpy as np
import pytest
import trimesh

from sim.raycast import RAYCASTERS, make_raycaster, segment_occluded


def box(center, extents=(1.0, 1.0, 1.0)):
    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices + np.asarray(center), dtype=np.float32), np.asarray(m.faces)


def scene():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.7)
    ground = (np.array([[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], np.float32),
              np.array([[0, 1, 2], [0, 2, 3]]))
    return [box([3, 0, 0.5]), box([0, 3, 1.0], (0.5, 0.5, 2.0)),
            (np.asarray(sphere.vertices + [-3, -1, 1.2], np.float32), np.asarray(sphere.faces)),
            ground]


@pytest.mark.parametrize("name", sorted(RAYCASTERS))
def test_known_hits_misses_and_normals(name):
    caster = make_raycaster(name).build([box([3, 0, 0]), box([0, 0, 5])])
    origins = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [3, 0, -5]], np.float32)
    dirs = np.array([[1, 0, 0], [0, 0, 1], [0, 1, 0], [0, 0, 2]], np.float32)
    hits = caster.cast(origins, dirs)
    np.testing.assert_allclose(hits.t[:2], [2.5, 4.5], atol=1e-5)
    assert hits.t[3] == pytest.approx(2.25, abs=1e-5)  # t is in units of |dir|
    assert hits.mesh_id.tolist() == [0, 1, -1, 0]
    assert np.isinf(hits.t[2]) and hits.prim_id[2] == -1
    np.testing.assert_allclose(hits.normal[0], [-1, 0, 0], atol=1e-6)  # outward face normal
    np.testing.assert_allclose(hits.normal[1], [0, 0, -1], atol=1e-6)
    np.testing.assert_array_equal(hits.normal[2], 0)
    assert hits.t.dtype == np.float32 and hits.mesh_id.dtype == np.int32
    assert hits.prim_id.dtype == np.int32 and hits.normal.dtype == np.float32
    np.testing.assert_allclose(hits.points(origins, dirs)[0], [2.5, 0, 0], atol=1e-5)


def test_backends_agree_on_a_scene():
    rng = np.random.default_rng(3)
    meshes = scene()
    dirs = rng.normal(size=(20000, 3))
    dirs[:, 2] -= 0.3
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.tile([0.2, -0.3, 1.5], (len(dirs), 1))
    a = make_raycaster("open3d").build(meshes).cast(origins, dirs)
    b = make_raycaster("embree").build(meshes).cast(origins, dirs)
    assert 0.3 < a.hit.mean() < 1.0
    assert np.mean(a.mesh_id == b.mesh_id) > 0.999  # only edge/vertex-grazing rays may differ
    same = (a.mesh_id == b.mesh_id) & a.hit
    np.testing.assert_allclose(a.t[same], b.t[same], atol=1e-4)
    assert np.mean(a.prim_id[same] == b.prim_id[same]) > 0.999
    close = a.prim_id == b.prim_id
    np.testing.assert_allclose(a.normal[same & close], b.normal[same & close], atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(a.normal[a.hit], axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("name", sorted(RAYCASTERS))
def test_cast_rays6_equals_cast_and_empty_scene_misses(name):
    caster = make_raycaster(name).build(scene())
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(500, 3)).astype(np.float32)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.tile(np.float32([0, 0, 1]), (500, 1))
    a = caster.cast(origins, dirs)
    b = caster.cast_rays6(np.concatenate([origins, dirs], 1))
    np.testing.assert_array_equal(a.mesh_id, b.mesh_id)
    np.testing.assert_array_equal(a.t, b.t)
    empty = make_raycaster(name).build([]).cast(origins, dirs)
    assert not empty.hit.any() and np.isinf(empty.t).all()


def test_bad_input_errors():
    with pytest.raises(ValueError, match="raycaster: unknown backend"):
        make_raycaster("optix")
    caster = make_raycaster("open3d")
    with pytest.raises(ValueError, match="before build"):
        caster.cast(np.zeros((1, 3)), np.ones((1, 3)))
    v, f = box([0, 0, 0])
    with pytest.raises(ValueError, match=r"meshes\[1\].faces: index out of range"):
        caster.build([(v, f), (v, f + 100)])
    with pytest.raises(ValueError, match=r"meshes\[0\].vertices: expected shape"):
        caster.build([(v[:, :2], f)])
    caster.build([(v, f)])
    with pytest.raises(ValueError, match="origins: shape"):
        caster.cast(np.zeros((2, 3)), np.ones((3, 3)))


@pytest.mark.parametrize("name", sorted(RAYCASTERS))
def test_segment_occlusion(name):
    # mesh 0: blocker between camera and target; mesh 1: the target's own body; mesh 2: a box
    # in front of everything that the caller chooses to ignore
    meshes = [box([5, 0, 0]), box([10, 0, 0]), box([2, 5, 0])]
    caster = make_raycaster(name).build(meshes)
    origin = np.zeros(3)
    targets = np.array([
        [10, 0, 0],    # inside mesh 1, behind mesh 0 -> occluded
        [3, 0, 0],     # in front of the blocker -> visible
        [4.5, 0, 0],   # on the blocker's surface (within tolerance) -> visible
        [2, 5, 0],     # inside mesh 2 with mesh 2 as own body -> visible
        [4, 10, 0],    # behind ignored mesh 2 -> visible
    ])
    own = np.array([1, -1, -1, 2, -1])
    occ = segment_occluded(caster, origin, targets, own_mesh_id=own, ignore_mesh_ids=[])
    assert occ.tolist() == [True, False, False, False, True]
    occ = segment_occluded(caster, origin, targets, own_mesh_id=own, ignore_mesh_ids=[2])
    assert occ.tolist() == [True, False, False, False, False]


@pytest.mark.parametrize("name", sorted(RAYCASTERS))
def test_occlusion_steps_past_ignored_surfaces(name):
    # ignored box in front, a blocker behind it, target beyond: a second pass must find it
    caster = make_raycaster(name).build([box([3, 0, 0]), box([6, 0, 0])])
    occ = segment_occluded(caster, np.zeros(3), np.array([[9.0, 0, 0], [5.0, 0, 0]]),
                           ignore_mesh_ids=[0])
    assert occ.tolist() == [True, False]
