"""Camera rendering: pyrender offscreen RGB + metric depth for `sim.geometry.Camera` views.

    renderer = Renderer(RenderConfig(backend="egl"))
    renderer.set_static_meshes([RenderMesh(ground_v, ground_f, color=(0.4, 0.4, 0.4))])
    views = renderer.render_views(cameras, [RenderMesh(v, faces, color=c) for ...])
    rgb, depth = views[0]   # (H, W, 3) uint8, (H, W) float32 metres along the camera z, 0 = none

Backends: EGL (default; Mesa's EGL works without a GPU) or OSMesa (Debian libosmesa6), chosen with
PYOPENGL_PLATFORM, which PyOpenGL reads once per process: all Renderers of a process share one
backend. The package is `pyrender2` (import name `pyrender`), a fork without the PyOpenGL==3.1.0
pin that breaks OSMesa.

OpenCV -> OpenGL: pyrender cameras look down -z with y up, so the camera->world pose is
inverse(extrinsic) @ diag(1, -1, -1, 1). Its IntrinsicsCamera puts the principal point at window
coordinate cx, where pixel i spans [i, i + 1); OpenCV pixel centres are integers, so it receives
cx + 0.5 and cy + 0.5.

Lens distortion: OpenGL renders pinhole images. A camera with distortion is rendered as a pinhole
image on a canvas enlarged to contain every undistorted ray of the real image, then remapped:
each output pixel (u, v) looks up the pinhole pixel K undistort(K^-1 (u, v)) (bilinear for RGB,
nearest for depth so depth edges never blend). The lookup table is built once per camera.

Speed: one pyrender Scene and OffscreenRenderer per output resolution, kept between frames; a frame
only swaps the dynamic mesh nodes (vertex data changes when people move) and moves the camera and
head-light nodes per view. Static meshes (ground, props) stay uploaded until replaced.
"""
from __future__ import annotations

import math
import os
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from sim.geometry import Camera, invert_pose, scale_intrinsics, undistort_normalized

RENDER_BACKENDS = ("egl", "osmesa")
# OpenCV camera axes (x right, y down, z forward) -> OpenGL camera axes (x right, y up, z back)
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass
class RenderConfig:
    enabled: bool = True
    backend: str = "egl"                  # egl | osmesa (one per process, see module doc)
    scale: float = 1.0                    # output size = camera size * scale ...
    width: int | None = None              # ... or these overrides (one given: the other follows
    height: int | None = None             #     the camera's aspect); intrinsics scale with them
    ambient: float = 0.35                 # ambient light level, 0..1
    light_intensity: float = 3.0          # directional head-light (along each view's axis)
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    znear: float = 0.05
    zfar: float = 500.0
    distortion: bool = True               # apply the camera's lens distortion by remapping
    antialias: bool = False               # 4x MSAA colour; depth then comes from one sub-sample

    def validate(self) -> "RenderConfig":
        if self.backend not in RENDER_BACKENDS:
            raise ValueError(f"render.backend: unknown backend {self.backend!r}; choose one of "
                             f"{list(RENDER_BACKENDS)}")
        if not self.scale > 0:
            raise ValueError(f"render.scale: must be > 0, got {self.scale}")
        for key in ("width", "height"):
            value = getattr(self, key)
            if value is not None and (int(value) != value or value < 1):
                raise ValueError(f"render.{key}: must be a positive integer or null, got {value}")
        if not 0 <= self.ambient <= 1:
            raise ValueError(f"render.ambient: must be in [0, 1], got {self.ambient}")
        if not self.light_intensity >= 0:
            raise ValueError(f"render.light_intensity: must be >= 0, got {self.light_intensity}")
        if len(self.background) != 3 or not all(0 <= c <= 1 for c in self.background):
            raise ValueError(f"render.background: need 3 values in [0, 1], got {self.background}")
        if not 0 < self.znear < self.zfar:
            raise ValueError(f"render.znear: need 0 < znear < zfar, got {self.znear}, {self.zfar}")
        return self


@dataclass
class RenderMesh:
    """A triangle mesh to draw: one RGB colour in [0, 1] or per-vertex colours (n, 3)."""

    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[float, float, float] | np.ndarray = (0.7, 0.7, 0.7)
    vertex_colors: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.asarray(self.faces)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"mesh {self.name!r}.vertices: expected (n, 3), got "
                             f"{self.vertices.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise ValueError(f"mesh {self.name!r}.faces: expected (m, 3), got {self.faces.shape}")
        if self.faces.size and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise ValueError(f"mesh {self.name!r}.faces: index out of range")
        if self.vertex_colors is not None:
            vc = np.asarray(self.vertex_colors, dtype=np.float32)
            if vc.shape != self.vertices.shape:
                raise ValueError(f"mesh {self.name!r}.vertex_colors: expected "
                                 f"{self.vertices.shape}, got {vc.shape}")
            self.vertex_colors = vc


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (n, 3) float32 (winding-oriented)."""
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 * area
    flat = faces.reshape(-1)
    n = len(vertices)
    acc = np.stack([np.bincount(flat, weights=np.repeat(fn[:, k], 3), minlength=n)
                    for k in range(3)], axis=1)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return (acc / np.where(length > 0, length, 1.0)).astype(np.float32)


def _select_backend(backend: str) -> None:
    """Point PyOpenGL at `backend` before its first import; refuse a conflicting second choice."""
    import sys

    current = os.environ.get("PYOPENGL_PLATFORM")
    if ("OpenGL" in sys.modules or "pyrender" in sys.modules) and current != backend:
        raise ValueError(f"render.backend: PyOpenGL was already imported in this process with "
                         f"PYOPENGL_PLATFORM={current!r}; {backend!r} needs a new process")
    os.environ["PYOPENGL_PLATFORM"] = backend


@contextmanager
def _multisampling(pyrender_module, enabled: bool):
    """pyrender always rasterises into a 4x multisample buffer and resolves depth with
    GL_NEAREST, i.e. from one sub-sample off the pixel centre (errors of ~0.3 px times the depth
    gradient on slanted surfaces). With multisampling disabled GL rasterises at pixel centres, so
    the depth (and colour) of pixel (u, v) is that of the ray through (u, v) exactly. pyrender
    has no switch for it: its module-level glEnable is wrapped for the duration of our call."""
    if enabled:
        yield
        return
    import pyrender.renderer as module
    from OpenGL import GL

    original = module.glEnable

    def gl_enable(cap):
        if cap == GL.GL_MULTISAMPLE:
            return GL.glDisable(cap)
        return original(cap)

    module.glEnable = gl_enable
    try:
        yield
    finally:
        module.glEnable = original


class _DistortionRemap:
    """Lookup from a distorted output image into an enlarged pinhole canvas (see module doc)."""

    def __init__(self, cam: Camera):
        K, W, H = cam.K, cam.width, cam.height
        uu, vv = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        xd = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1]], -1)
        xu = undistort_normalized(xd.reshape(-1, 2), cam.dist)
        # a pixel beyond the lens model's fold has no ray (NaN): it looks up nothing (left empty)
        ray = np.isfinite(xu).all(-1)
        xu = np.where(ray[:, None], xu, 1e6)
        up = K[0, 0] * xu[:, 0] + K[0, 2]
        vp = K[1, 1] * xu[:, 1] + K[1, 2]
        # enlarge the canvas to contain every looked-up pixel (bounded to 2x per side)
        ox = int(min(W, max(0.0, math.ceil(max(-up[ray].min(initial=0.0), up[ray].max(initial=0.0) - (W - 1)))) + 1))
        oy = int(min(H, max(0.0, math.ceil(max(-vp[ray].min(initial=0.0), vp[ray].max(initial=0.0) - (H - 1)))) + 1))
        self.canvas = Camera(K=np.array([[K[0, 0], 0, K[0, 2] + ox], [0, K[1, 1], K[1, 2] + oy],
                                         [0, 0, 1]]), R=cam.R, t=cam.t, width=W + 2 * ox,
                             height=H + 2 * oy, name=cam.name)
        Wc, Hc = self.canvas.width, self.canvas.height
        up, vp = up + ox, vp + oy
        inside = (up >= 0) & (up <= Wc - 1) & (vp >= 0) & (vp <= Hc - 1)
        u0 = np.clip(np.floor(up), 0, Wc - 2).astype(np.int64)
        v0 = np.clip(np.floor(vp), 0, Hc - 2).astype(np.int64)
        fu = np.clip(up - u0, 0, 1).astype(np.float32)
        fv = np.clip(vp - v0, 0, 1).astype(np.float32)
        base = v0 * Wc + u0
        self.taps = [base, base + 1, base + Wc, base + Wc + 1]
        self.weights = [(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv]
        self.nearest = (np.clip(np.rint(vp), 0, Hc - 1).astype(np.int64) * Wc
                        + np.clip(np.rint(up), 0, Wc - 1).astype(np.int64))
        self.inside = inside
        self.shape = (H, W)

    def apply(self, rgb: np.ndarray, depth: np.ndarray, background: np.ndarray):
        flat = rgb.reshape(-1, 3).astype(np.float32)
        out = sum(flat[t] * w[:, None] for t, w in zip(self.taps, self.weights))
        out[~self.inside] = background
        # Depth: 1/z is affine in image coordinates on a plane, so interpolating inverse depth is
        # exact inside a face. Where the 4 taps straddle a depth edge (or background), take the
        # nearest pixel instead, so depths of different surfaces never blend.
        flat_d = depth.reshape(-1)
        taps = [flat_d[t] for t in self.taps]
        lo, hi = np.minimum.reduce(taps), np.maximum.reduce(taps)
        smooth = (lo > 0) & (hi - lo < 0.02 * lo + 0.01)
        inv = sum(np.where(smooth, 1.0 / np.where(smooth, d, 1.0), 0.0) * w
                  for d, w in zip(taps, self.weights))
        d = np.where(smooth, 1.0 / np.where(smooth, inv, 1.0), flat_d[self.nearest])
        d = d.astype(np.float32)
        d[~self.inside] = 0.0
        H, W = self.shape
        return np.clip(np.rint(out), 0, 255).astype(np.uint8).reshape(H, W, 3), d.reshape(H, W)


_LIVE_EGL_CONTEXTS = [0]


def _new_offscreen(pyrender_module, width: int, height: int):
    renderer = pyrender_module.OffscreenRenderer(width, height)
    if type(renderer._platform).__name__ == "EGLPlatform":
        _LIVE_EGL_CONTEXTS[0] += 1
    return renderer


def _delete_offscreen(renderer) -> None:
    """pyrender's delete() calls eglTerminate on the EGL display, which every context of the
    process shares: deleting one renderer would break all others. Destroy only this context and
    terminate the display with the last one."""
    platform = getattr(renderer, "_platform", None)
    if platform is None:
        return
    if type(platform).__name__ != "EGLPlatform":
        renderer.delete()
        return
    from OpenGL.EGL import (EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent,
                            eglTerminate)

    platform.make_current()
    renderer._renderer.delete()
    display = platform._egl_display
    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
    eglDestroyContext(display, platform._egl_context)
    platform._egl_context = None
    platform._egl_display = None
    renderer._renderer = None
    renderer._platform = None
    _LIVE_EGL_CONTEXTS[0] -= 1
    if _LIVE_EGL_CONTEXTS[0] == 0:
        eglTerminate(display)


@dataclass
class _Target:
    """Everything bound to one GL context: the renderer, its scene and node handles."""

    renderer: object
    scene: object
    camera_node: object
    light_node: object
    static_nodes: list = field(default_factory=list)
    dynamic_nodes: list = field(default_factory=list)
    static_version: int = -1
    dynamic_version: int = -1


class Renderer:
    """Renders RGB + depth of the current meshes from `sim.geometry.Camera` views."""

    def __init__(self, cfg: RenderConfig | None = None):
        self.cfg = (cfg or RenderConfig()).validate()
        if not self.cfg.enabled:
            raise ValueError("render.enabled: rendering is disabled in this config")
        _select_backend(self.cfg.backend)
        import pyrender

        self._pyrender = pyrender
        self._targets: dict[tuple[int, int], _Target] = {}
        self._static: list[RenderMesh] = []
        self._dynamic: list[RenderMesh] = []
        self._static_version = 0
        self._dynamic_version = 0
        self._remaps: dict[bytes, _DistortionRemap] = {}
        self._background = np.asarray(self.cfg.background, dtype=np.float32) * 255

    # --- scene content ----------------------------------------------------------------------
    def set_static_meshes(self, meshes: list[RenderMesh]) -> None:
        """Meshes that stay until replaced (ground, props); uploaded once per resolution."""
        self._static = [m if isinstance(m, RenderMesh) else RenderMesh(*m) for m in meshes]
        self._static_version += 1

    def set_meshes(self, meshes: list[RenderMesh]) -> None:
        """This frame's moving meshes (people); replaces the previous frame's."""
        self._dynamic = [m if isinstance(m, RenderMesh) else RenderMesh(*m) for m in meshes]
        self._dynamic_version += 1

    def _pyrender_mesh(self, m: RenderMesh):
        pyrender = self._pyrender
        color = np.ones(4, dtype=np.float32)
        color[:3] = m.color if m.vertex_colors is None else 1.0
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=color, metallicFactor=0.0, roughnessFactor=0.8)
        colors = None
        if m.vertex_colors is not None:
            colors = np.concatenate([m.vertex_colors, np.ones((len(m.vertices), 1), np.float32)], 1)
        prim = pyrender.Primitive(positions=m.vertices, normals=vertex_normals(m.vertices, m.faces),
                                  color_0=colors, indices=m.faces.astype(np.uint32),
                                  material=material)
        return pyrender.Mesh(primitives=[prim])

    def _sync(self, target: _Target) -> None:
        scene = target.scene
        if target.static_version != self._static_version:
            for node in target.static_nodes:
                scene.remove_node(node)
            target.static_nodes = [scene.add(self._pyrender_mesh(m)) for m in self._static]
            target.static_version = self._static_version
        if target.dynamic_version != self._dynamic_version:
            for node in target.dynamic_nodes:
                scene.remove_node(node)
            target.dynamic_nodes = [scene.add(self._pyrender_mesh(m)) for m in self._dynamic]
            target.dynamic_version = self._dynamic_version

    # --- cameras ----------------------------------------------------------------------------
    def output_camera(self, camera: Camera) -> Camera:
        """The camera at the configured output size (intrinsics scaled accordingly)."""
        w, h = self.cfg.width, self.cfg.height
        if w is None and h is None:
            factor = self.cfg.scale
            return camera if factor == 1.0 else camera.scaled(factor)
        sx = w / camera.width if w is not None else h / camera.height
        sy = h / camera.height if h is not None else sx
        w = w if w is not None else int(round(camera.width * sx))
        h = h if h is not None else int(round(camera.height * sy))
        if (w, h) == (camera.width, camera.height):
            return camera
        return Camera(K=scale_intrinsics(camera.K, sx, sy), R=camera.R, t=camera.t, width=w, height=h,
                      dist=camera.dist, name=camera.name)

    def _target(self, width: int, height: int) -> _Target:
        key = (width, height)
        if key not in self._targets:
            pyrender = self._pyrender
            a = self.cfg.ambient
            scene = pyrender.Scene(bg_color=np.r_[self.cfg.background, 1.0],
                                   ambient_light=np.array([a, a, a]))
            cam = pyrender.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0, znear=self.cfg.znear,
                                            zfar=self.cfg.zfar)
            camera_node = scene.add(cam, pose=np.eye(4))
            light = pyrender.DirectionalLight(color=np.ones(3), intensity=self.cfg.light_intensity)
            light_node = scene.add(light, pose=np.eye(4))
            self._targets[key] = _Target(_new_offscreen(pyrender, width, height), scene,
                                         camera_node, light_node)
        return self._targets[key]

    def _render_pinhole(self, cam: Camera):
        if abs(cam.K[0, 1]) > 1e-9:
            raise ValueError(f"camera {cam.name!r}.K: skew is not supported by the renderer")
        target = self._target(cam.width, cam.height)
        self._sync(target)
        gl_cam = target.camera_node.camera
        gl_cam.fx, gl_cam.fy = cam.K[0, 0], cam.K[1, 1]
        gl_cam.cx, gl_cam.cy = cam.K[0, 2] + 0.5, cam.K[1, 2] + 0.5  # integer pixel centres
        pose = invert_pose(cam.extrinsic) @ _CV_TO_GL
        target.scene.set_pose(target.camera_node, pose)
        target.scene.set_pose(target.light_node, pose)  # head-light along the view axis
        with _multisampling(self._pyrender, self.cfg.antialias):
            rgb, depth = target.renderer.render(target.scene)
        return rgb, depth

    def render(self, camera: Camera, meshes: list[RenderMesh] | None = None):
        """(rgb (H,W,3) uint8, depth (H,W) float32 metres along camera z, 0 = background).

        `meshes` (optional) replaces the dynamic meshes first, as `set_meshes` does."""
        if meshes is not None:
            self.set_meshes(meshes)
        cam = self.output_camera(camera)
        if not (self.cfg.distortion and np.any(cam.dist)):
            return self._render_pinhole(cam)
        key = np.concatenate([cam.K.ravel(), cam.dist, [cam.width, cam.height]]).tobytes()
        remap = self._remaps.get(key)
        if remap is None:
            remap = self._remaps[key] = _DistortionRemap(cam)
        # the remap is shared by cameras of equal intrinsics: pose its canvas for *this* camera
        canvas = Camera(K=remap.canvas.K, R=cam.R, t=cam.t, width=remap.canvas.width,
                        height=remap.canvas.height, name=cam.name)
        rgb, depth = self._render_pinhole(canvas)
        return remap.apply(rgb, depth, self._background)

    def render_views(self, cameras: list[Camera], meshes: list[RenderMesh] | None = None):
        """`render` for several views of the same frame (the meshes are uploaded once)."""
        if meshes is not None:
            self.set_meshes(meshes)
        return [self.render(cam) for cam in cameras]

    def bare_pyrender(self, camera: Camera):
        """(scene, OffscreenRenderer) with the current content already uploaded, posed for
        `camera`: what `sim.sensor_bench.render_overhead` times as the bare render call."""
        cam = self.output_camera(camera)
        self._render_pinhole(cam)
        target = self._targets[(cam.width, cam.height)]
        return target.scene, target.renderer

    def close(self) -> None:
        """Free the GL contexts (safe to call twice; also done when the Renderer is collected)."""
        for target in self._targets.values():
            _delete_offscreen(target.renderer)
        self._targets.clear()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
