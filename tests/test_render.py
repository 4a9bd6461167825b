import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from sim.geometry import Camera
from sim.raycast import make_raycaster
from sim.render import RenderConfig, RenderMesh, Renderer, vertex_normals

REPO = Path(__file__).resolve().parents[1]
W, H = 160, 120


@pytest.fixture(scope="module")
def renderer():
    try:
        r = Renderer(RenderConfig(backend="egl"))
        r.render(Camera.look_at([3, 0, 1], [0, 0, 1], 8, 6, fx=8), [])
    except Exception as exc:  # no EGL display/driver on this machine: documented skip
        pytest.skip(f"EGL offscreen rendering unavailable: {exc}")
    yield r
    r.close()


def box_mesh(center, extents=(1.0, 1.0, 1.0)):
    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices + np.asarray(center), np.float32), np.asarray(m.faces)


def raycast_depth(cam, meshes):
    uv = np.stack(np.meshgrid(np.arange(cam.width), np.arange(cam.height)), -1).reshape(-1, 2)
    dirs = cam.pixel_rays(uv)
    hits = make_raycaster("open3d").build(meshes).cast(np.broadcast_to(cam.center, dirs.shape),
                                                       dirs)
    return (hits.t * (dirs @ cam.R[2])).reshape(cam.height, cam.width)  # inf on miss


def test_depth_equals_raycast_z_and_box_centre_projects_onto_box(renderer):
    center = np.array([0.3, -0.2, 0.5])
    v, f = box_mesh(center)
    cam = Camera.look_at([4, -3, 2.5], center, W, H, fx=150, cx=81.3, cy=57.8)  # oblique faces
    rgb, depth = renderer.render(cam, [RenderMesh(v, f, color=(1.0, 0.0, 0.0))])
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    assert depth.shape == (H, W) and depth.dtype == np.float32
    z = raycast_depth(cam, [(v, f)])
    box_px = depth > 0
    assert 500 < box_px.sum() < W * H / 2
    # same silhouette, and pixel-centre depth equal to the ray cast (a half-pixel shift would
    # show up here as centimetres on the slanted faces)
    assert (box_px != np.isfinite(z)).sum() <= 3
    both = box_px & np.isfinite(z)
    np.testing.assert_allclose(depth[both], z[both], atol=2e-3)
    assert np.median(np.abs(depth[both] - z[both])) < 5e-4
    uv, d = cam.project(center[None])
    u, vv = np.rint(uv[0]).astype(int)
    assert box_px[vv, u] and depth[vv, u] < d[0]  # the front surface is nearer than the centre
    assert rgb[vv, u, 0] > 100 and rgb[vv, u, 1] < 80  # red box
    np.testing.assert_array_equal(rgb[~box_px], 0)  # black background
    np.testing.assert_array_equal(depth[~box_px], 0)


def test_scene_is_reused_and_meshes_move_between_frames(renderer):
    v, f = box_mesh([0, 0, 0.5])
    ground = (np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], np.float32),
              np.array([[0, 1, 2], [0, 2, 3]]))
    renderer.set_static_meshes([RenderMesh(*ground, color=(0.2, 0.6, 0.2))])
    cam = Camera.look_at([5, 0, 2], [0, 0, 0.5], W, H, fx=120)
    _, d1 = renderer.render(cam, [RenderMesh(v, f, color=(0, 0, 1))])
    target = renderer._targets[(W, H)]
    nodes = len(target.scene.nodes)
    _, d2 = renderer.render(cam, [RenderMesh(v + [1.0, 0, 0], f, color=(0, 0, 1))])
    assert len(target.scene.nodes) == nodes  # swapped, not accumulated
    assert np.abs(d1 - d2).max() > 0.5  # the box moved in the image
    z = raycast_depth(cam, [(v + [1.0, 0, 0], f), ground])
    hit = np.isfinite(z) & (d2 > 0)
    assert ((d2 > 0) != np.isfinite(z)).sum() <= 5 and hit.mean() > 0.3
    np.testing.assert_allclose(d2[hit], z[hit], atol=3e-3)
    renderer.set_static_meshes([])


def test_lens_distortion_is_applied_by_remapping(renderer):
    v, f = box_mesh([0, 0, 1.0], (0.6, 0.6, 2.0))
    pinhole = Camera.look_at([3, -2, 1.5], [0.3, 1.2, 1.0], W, H, fx=110)  # box off-centre
    cam = Camera(K=pinhole.K, R=pinhole.R, t=pinhole.t, width=W, height=H,
                 dist=[-0.3, 0.08, 0.002, -0.001, 0.0])
    _, depth = renderer.render(cam, [RenderMesh(v, f)])
    _, depth_pinhole = renderer.render(pinhole)
    z = raycast_depth(cam, [(v, f)])  # rays through the distorted pixels (undistorted)
    box_px = depth > 0
    assert (box_px != np.isfinite(z)).sum() < 0.03 * box_px.sum()
    assert (box_px != (depth_pinhole > 0)).sum() > 0.1 * box_px.sum()  # distortion changed it
    both = box_px & np.isfinite(z)
    assert np.median(np.abs(depth[both] - z[both])) < 3e-3
    # box corners projected with the distortion model land on (or next to) box pixels
    corners = v[np.abs(v[:, 2] - 1.0) > 0.9]
    uv, _ = cam.project(corners)
    visible = cam.in_image(uv, margin=2)
    for u, vv in np.rint(uv[visible]).astype(int):
        assert box_px[max(vv - 1, 0):vv + 2, max(u - 1, 0):u + 2].any()


def test_output_size_scaling_and_vertex_colours(renderer):
    small = Renderer(RenderConfig(scale=0.5))
    v, f = box_mesh([0, 0, 0.5])
    colours = np.tile([[0.0, 1.0, 0.0]], (len(v), 1))
    cam = Camera.look_at([4, 0, 0.5], [0, 0, 0.5], W, H, fx=150)
    rgb, depth = small.render(cam, [RenderMesh(v, f, vertex_colors=colours)])
    assert rgb.shape == (H // 2, W // 2, 3)
    c = rgb[H // 4, W // 4]
    assert c[1] > 100 and c[0] < 60 and c[2] < 60
    assert depth[H // 4, W // 4] == pytest.approx(3.5, abs=1e-3)
    small.close()
    # an explicit output size: the box centre still lands where the scaled camera projects it
    sized = Renderer(RenderConfig(width=100, height=50))
    rgb, depth = sized.render(cam, [RenderMesh(v, f, vertex_colors=colours)])
    assert rgb.shape == (50, 100, 3)
    out_cam = sized.output_camera(cam)
    uv, _ = out_cam.project(np.array([[0.0, 0.0, 0.5]]))
    u, vv = np.rint(uv[0]).astype(int)
    assert depth[vv, u] == pytest.approx(3.5, abs=1e-3)
    sized.close()


def test_config_and_mesh_validation():
    with pytest.raises(ValueError, match="render.backend"):
        RenderConfig(backend="vulkan").validate()
    with pytest.raises(ValueError, match="render.znear"):
        RenderConfig(znear=10, zfar=1).validate()
    with pytest.raises(ValueError, match=r"vertex_colors"):
        RenderMesh(np.zeros((3, 3)), [[0, 1, 2]], vertex_colors=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"faces: index out of range"):
        RenderMesh(np.zeros((3, 3)), [[0, 1, 3]])


def test_vertex_normals_point_outwards():
    v, f = box_mesh([0, 0, 0])
    n = vertex_normals(v, f)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5)
    assert (np.einsum("ij,ij->i", n, v) > 0).all()


_OSMESA_SCRIPT = """
import json, numpy as np, trimesh
from sim.geometry import Camera
from sim.render import RenderConfig, RenderMesh, Renderer
m = trimesh.creation.box()
r = Renderer(RenderConfig(backend="osmesa"))
cam = Camera.look_at([4, 0, 0], [0, 0, 0], 64, 48, fx=60)
rgb, depth = r.render(cam, [RenderMesh(m.vertices, m.faces, color=(1, 1, 0))])
print(json.dumps({"depth": float(depth[24, 32]), "covered": int((depth > 0).sum()),
                  "rgb": rgb[24, 32].tolist()}))
"""


def test_osmesa_backend_renders_the_same_depth():
    if not any(Path(p).exists() for p in ("/usr/lib/x86_64-linux-gnu/libOSMesa.so.8",
                                          "/usr/lib/aarch64-linux-gnu/libOSMesa.so.8")):
        pytest.skip("libosmesa6 not installed")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("PYOPENGL_PLATFORM", None)
    out = subprocess.run([sys.executable, "-c", _OSMESA_SCRIPT], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["depth"] == pytest.approx(3.5, abs=1e-3)
    assert res["covered"] > 100 and res["rgb"][0] > 100 and res["rgb"][2] < 60


def test_cameras_sharing_distorted_intrinsics_render_their_own_views(renderer):
    """Regression: the distortion remap is cached per intrinsics; each camera must still be
    rendered from its own pose."""
    v, f = box_mesh([0, 0, 1.0], (0.6, 0.6, 2.0))
    dist = [-0.2, 0.05, 0.0, 0.0, 0.0]
    cams = []
    for eye in ([3, -2, 1.5], [-3, -1, 1.2], [0.5, 3.5, 2.0]):
        p = Camera.look_at(eye, [0.8, 0.0, 1.0], W, H, fx=110)
        cams.append(Camera(K=p.K, R=p.R, t=p.t, width=W, height=H, dist=dist))
    depths = [d for _, d in renderer.render_views(cams, [RenderMesh(v, f)])]
    for cam, depth in zip(cams, depths):
        z = raycast_depth(cam, [(v, f)])
        both = (depth > 0) & np.isfinite(z)
        assert ((depth > 0) != np.isfinite(z)).sum() < 0.03 * max(1, (depth > 0).sum())
        assert np.median(np.abs(depth[both] - z[both])) < 3e-3
    assert not np.array_equal(depths[0] > 0, depths[1] > 0)
