"""Label functions on hand-built scenes: occlusion by ray tests, boxes, detections, point labels."""
import numpy as np
import trimesh

from sim.config import LabelConfig
from sim.geometry import Camera
from sim.labels import (fit_boxes, heading_yaw, occlusion_mask, point_labels, project_joints,
                        simulate_detections)
from sim.raycast import make_raycaster
from sim.skeleton import FLIP15, J15


def standing_person(x, y, height=1.8):
    """A person-sized cylinder (radius 0.25 m) and 15 joints inside it, facing +x."""
    cyl = trimesh.creation.cylinder(radius=0.25, height=height, sections=32)
    cyl.apply_translation([x, y, height / 2])
    joints = np.zeros((15, 3))
    joints[:, 0] = x
    joints[:, 1] = y + np.linspace(-0.15, 0.15, 15)
    joints[:, 2] = np.linspace(0.1, height - 0.1, 15)
    return (np.asarray(cyl.vertices, np.float32), np.asarray(cyl.faces, np.int32)), joints


def test_person_behind_another_is_occluded_only_in_that_view():
    front_mesh, front_joints = standing_person(5.0, 0.0)
    back_mesh, back_joints = standing_person(8.0, 0.0)
    caster = make_raycaster("open3d").build([front_mesh, back_mesh])
    cams = [Camera.look_at([0, 0, 0.9], [8, 0, 0.9], 640, 480, fx=500, name="behind"),
            Camera.look_at([6.5, -6, 0.9], [6.5, 0, 0.9], 640, 480, fx=500, name="side")]
    joints = np.stack([front_joints, back_joints])
    occ = occlusion_mask(caster, cams, joints, np.array([0, 1]), tolerance=0.05)
    assert not occ[0].any(), "the front person is never occluded (own surface is stepped over)"
    assert occ[1, 0].all(), "the back person is hidden behind the front one in the first view"
    assert not occ[1, 1].any(), "and fully visible from the side"
    # an ignored/absent blocker: without the front mesh nothing is occluded
    caster2 = make_raycaster("open3d").build([back_mesh])
    assert not occlusion_mask(caster2, cams, back_joints[None], np.array([0]), 0.05).any()


def test_fit_boxes_and_heading():
    verts = np.array([[x, y, z] for x in (-0.2, 0.2) for y in (-0.4, 0.4) for z in (0.0, 1.8)], float)
    a = np.pi / 6
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    world = verts @ R.T + [3.0, -1.0, 0.0]
    box = fit_boxes(world[None], np.array([a]))[0]
    np.testing.assert_allclose(box, [3.0, -1.0, 0.9, 0.4, 0.8, 1.8, a], atol=1e-9)
    j = np.zeros((1, 15, 3))
    j[0, J15["l_hip"]] = [0, 0.1, 1]
    j[0, J15["r_hip"]] = [0, -0.1, 1]
    j[0, J15["l_shoulder"]] = [0, 0.2, 1.5]
    j[0, J15["r_shoulder"]] = [0, -0.2, 1.5]
    np.testing.assert_allclose(heading_yaw(j), [0.0], atol=1e-12)  # left is +y -> facing +x


def test_simulated_detections_noise_misses_and_swaps():
    cam = Camera.look_at([0, -10, 1], [0, 0, 1], 1000, 800, fx=1000)
    joints = np.zeros((40, 15, 3))
    joints[..., 0] = np.linspace(-0.3, 0.3, 15)
    joints[..., 2] = np.linspace(0.1, 1.7, 15)
    uv, inside, depth = project_joints(joints, [cam])
    visible = inside.copy()
    visible[:20, 0, :5] = False  # some occluded joints
    cfg = LabelConfig(det2d_swap_prob=0.0, det2d_outlier_prob=0.0, det2d_miss_prob=0.0,
                      det2d_miss_occluded_prob=1.0)
    det = simulate_detections(uv, inside, visible, depth, [cam], cfg, np.random.default_rng(0))
    assert det.shape == (40, 1, 15, 3)
    assert np.all(det[:20, 0, :5, 2] == 0) and np.isnan(det[:20, 0, :5, :2]).all()
    err = np.linalg.norm(det[20:, 0, :, :2] - uv[20:, 0], axis=-1)
    assert 1.0 < err.mean() < 10.0  # ~4 px sigma at 10 m and f = 1000 px
    again = simulate_detections(uv, inside, visible, depth, [cam], cfg, np.random.default_rng(0))
    np.testing.assert_array_equal(np.nan_to_num(det), np.nan_to_num(again))
    swap_cfg = LabelConfig(det2d_swap_prob=1.0, det2d_sigma_px=0.0, det2d_outlier_prob=0.0, det2d_miss_prob=0.0)
    sw = simulate_detections(uv, inside, inside, depth, [cam], swap_cfg, np.random.default_rng(0))
    np.testing.assert_allclose(sw[:, 0, :, :2], uv[:, 0][:, list(FLIP15)], atol=1e-3)


def test_point_labels_map_meshes_to_people_and_parts():
    mesh_id = np.array([0, 1, 2, -1, 1])
    prim_id = np.array([3, 0, 5, -1, 1])
    person, part = point_labels(mesh_id, prim_id, np.array([7, 9]), np.array([0, 1, 2, 3], np.int16), 2)
    np.testing.assert_array_equal(person, [7, 9, -1, -1, 9])
    np.testing.assert_array_equal(part, [3, 0, -1, -1, 1])
