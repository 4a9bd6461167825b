"""Sensor benchmarks: LiDAR scan efficiency, scene build cost, ray-casting backends, render overhead.

Each function returns a dict of `name: value` figures (the project's `python -m sim.bench` prints
them); `python -m sim.sensor_bench` runs them all and prints the lines. The scene is synthetic and
body-sized (capsules subdivided to ~27k triangles, the face count of an anny body) so the figures do
not depend on the avatar module:
- 10 bodies spread over a 12 m x 8 m area of a 40 m x 20 m ground, 4 Mid-100 LiDARs (0.1 s frames,
  120,000 rays) at the corners, 3 m high, aimed at the centre.

Definitions
- lidar_scan_efficiency = end-to-end scan rays/s (ray generation + cast + return model + point
  output, all 4 LiDARs, `Lidar.scan`) / bare Open3D `cast_rays` rays/s on the same built scene and
  the same rays (prebuilt (N, 6) tensor), timed in the same run. Target >= 0.5.
- lidar_scene_build_ms: `Raycaster.build` of the 11 meshes (paid once per frame: people move).
- raycast_<backend>_mrays_s / raycast_<backend>_build_ms: the backend comparison.
- render_overhead = per-view time of `Renderer.render_views` for a new frame (mesh upload + 4 views
  of RGB + depth) / one bare pyrender `OffscreenRenderer.render` of the same, already uploaded scene
  at the same resolution. Target <= 1.5.
Timings are the median of a few repetitions after a warm-up (the LiDAR efficiency: best of 15
alternating runs on each side, the least disturbed figure on shared cores).
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from sim.geometry import Camera, lidar_look_at
from sim.lidar import Lidar, lidar_config, lidar_rng, make_pattern, scan_rig
from sim.raycast import make_raycaster

BODY_TRIANGLES = 27_420


def _median_seconds(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def body_like_mesh(height: float = 1.7, radius: float = 0.22,
                   target_faces: int = BODY_TRIANGLES) -> tuple[np.ndarray, np.ndarray]:
    """A capsule standing on z = 0 with about `target_faces` triangles (an anny body has 27,420)."""
    import trimesh

    # trimesh's capsule has about 2 * count[0] * count[1] faces
    rings = int(round(np.sqrt(target_faces / 2 / 1.4)))
    mesh = trimesh.creation.capsule(height=height - 2 * radius, radius=radius,
                                    count=[rings, int(round(rings * 1.4))])
    v = np.asarray(mesh.vertices, dtype=np.float32)
    v[:, 2] -= v[:, 2].min()
    return v, np.asarray(mesh.faces, dtype=np.int32)


def ground_mesh(size_x: float = 40.0, size_y: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[-size_x / 2, -size_y / 2, 0], [size_x / 2, -size_y / 2, 0],
                  [size_x / 2, size_y / 2, 0], [-size_x / 2, size_y / 2, 0]], dtype=np.float32)
    return v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)


def bench_scene(num_bodies: int = 10, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Bodies at random, non-overlapping places in a 12 m x 8 m area, plus the ground (last)."""
    rng = np.random.default_rng(seed)
    v, f = body_like_mesh()
    placed: list[np.ndarray] = []
    while len(placed) < num_bodies:
        xy = rng.uniform([-6, -4], [6, 4])
        if all(np.linalg.norm(xy - p) > 0.8 for p in placed):
            placed.append(xy)
    meshes = [(v + np.array([xy[0], xy[1], 0], dtype=np.float32), f) for xy in placed]
    meshes.append(ground_mesh())
    return meshes


def bench_lidars(model: str = "mid100", integration_s: float = 0.1) -> list[Lidar]:
    cfg = lidar_config(model=model, integration_s=integration_s)
    pattern = make_pattern(cfg)  # shared: its direction table is built once
    corners = [(-17, -9), (17, -9), (17, 9), (-17, 9)]
    return [Lidar(f"lidar{i}", lidar_look_at([x, y, 3.0], [0.0, 0.0, 1.0]), pattern, cfg.noise)
            for i, (x, y) in enumerate(corners)]


def lidar_scan_efficiency(repeats: int = 15) -> dict[str, float]:
    """End-to-end scan rate vs bare Open3D cast_rays on the same scene and rays (see module doc)."""
    import open3d as o3d

    meshes = bench_scene()
    caster = make_raycaster("open3d")
    build_s = _median_seconds(lambda: caster.build(meshes), repeats=3)
    cpu = time.process_time()
    for _ in range(3):
        caster.build(meshes)
    build_cpu_s = (time.process_time() - cpu) / 3  # less sensitive to other jobs' load
    lidars = bench_lidars()

    frame = [0]

    def scan_all():
        frame[0] += 1
        return scan_rig(lidars, caster, [lidar_rng(0, i, frame[0]) for i in range(len(lidars))])

    # the same rays as the scans, as the bare call would get them
    rays = np.concatenate([lid.world_rays(lidar_rng(0, i, 1))[0] for i, lid in enumerate(lidars)])
    rays_t = o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays))
    scene = caster._scene  # the built RaycastingScene: the bare baseline uses it directly
    n_rays = len(rays)
    # Alternate bare and end-to-end timings so both see the same load on shared cores.
    scan_all()
    scene.cast_rays(rays_t)
    bare, scan = [], []
    bare_cpu = scan_cpu = 0.0
    for _ in range(max(3, repeats)):
        start, cpu = time.perf_counter(), time.process_time()
        scene.cast_rays(rays_t)
        bare.append(time.perf_counter() - start)
        bare_cpu += time.process_time() - cpu
        start, cpu = time.perf_counter(), time.process_time()
        scan_all()
        scan.append(time.perf_counter() - start)
        scan_cpu += time.process_time() - cpu
    # best-of-n on both sides: on shared cores the minimum is the least disturbed measurement
    bare_s, scan_s = float(np.min(bare)), float(np.min(scan))
    ratio = bare_s / scan_s
    points = sum(len(s) for s in scan_all())
    return {
        "lidar_scan_efficiency": round(ratio, 3),
        # the same ratio in process CPU time (all threads): less sensitive to other load
        "lidar_scan_efficiency_cpu_time": round(bare_cpu / scan_cpu, 3),
        "lidar_scan_mrays_s": round(n_rays / scan_s / 1e6, 2),
        "lidar_bare_cast_mrays_s": round(n_rays / bare_s / 1e6, 2),
        "lidar_rays_per_frame": n_rays,
        "lidar_points_per_frame": points,
        "lidar_scene_build_ms": round(build_s * 1e3, 1),
        "lidar_scene_build_cpu_ms": round(build_cpu_s * 1e3, 1),
        "lidar_scene_triangles": int(sum(len(f) for _, f in meshes)),
    }


def raycaster_comparison(repeats: int = 3) -> dict[str, float]:
    """Mrays/s and build ms of each backend on the benchmark scene and the 4 x Mid-100 rays."""
    meshes = bench_scene()
    lidars = bench_lidars()
    rays = np.concatenate([lid.world_rays(lidar_rng(0, i, 1))[0] for i, lid in enumerate(lidars)])
    out: dict[str, float] = {}
    reference = None
    for name in ("open3d", "embree"):
        caster = make_raycaster(name)
        build_s = _median_seconds(lambda: caster.build(meshes), repeats=repeats)
        cast_s = _median_seconds(lambda: caster.cast_rays6(rays), repeats=repeats)
        hits = caster.cast_rays6(rays)
        if reference is None:
            reference = hits
        else:
            both = reference.hit & hits.hit
            out["raycast_backends_hit_agreement"] = round(float(np.mean(
                reference.mesh_id == hits.mesh_id)), 5)
            out["raycast_backends_max_t_diff_m"] = float(np.abs(
                reference.t[both] - hits.t[both]).max(initial=0.0))
        out[f"raycast_{name}_mrays_s"] = round(len(rays) / cast_s / 1e6, 2)
        out[f"raycast_{name}_build_ms"] = round(build_s * 1e3, 1)
    return out


def depth_image_vs_raycast(pixel_deg: float = 0.05) -> dict[str, float]:
    """The paper's depth-image sampling vs direct ray casting on one Mid-100 frame of the bench
    scene: per-ray hit-point error where both hit the same mesh, and the time ratio."""
    from sim.lidar import depth_image_hits

    meshes = bench_scene()
    caster = make_raycaster("open3d").build(meshes)
    lidar = bench_lidars()[0]
    rays, _ = lidar.world_rays(lidar_rng(0, 0, 1))
    direct_s = _median_seconds(lambda: caster.cast_rays6(rays), repeats=3)
    direct = caster.cast_rays6(rays)
    out: dict[str, float] = {}
    for interpolation in ("nearest", "bilinear"):
        start = time.perf_counter()
        sampled = depth_image_hits(lidar, caster, rays, pixel_deg, interpolation)
        sampled_s = time.perf_counter() - start
        both = direct.hit & (direct.mesh_id == sampled.mesh_id)
        err = np.abs(direct.t[both] - sampled.t[both])  # unit rays: point distance = |dt|
        out[f"depth_image_{interpolation}_median_err_cm"] = round(float(np.median(err)) * 100, 3)
        out[f"depth_image_{interpolation}_p95_err_cm"] = round(
            float(np.quantile(err, 0.95)) * 100, 3)
        out[f"depth_image_{interpolation}_mesh_agreement"] = round(
            float(np.mean(direct.mesh_id == sampled.mesh_id)), 4)
        out[f"depth_image_{interpolation}_time_ratio"] = round(sampled_s / direct_s, 1)
    return out


def render_overhead(width: int = 1280, height: int = 720, views: int = 4,
                    repeats: int = 3, backend: str = "egl") -> dict[str, float]:
    """Per-view Renderer time for a new frame / bare pyrender render of the same scene."""
    from sim.render import RenderConfig, RenderMesh, Renderer, _multisampling

    meshes = bench_scene()
    colors = np.random.default_rng(1).uniform(0.2, 0.9, (len(meshes), 3))
    renderer = Renderer(RenderConfig(backend=backend))
    cams = [Camera.look_at(eye, [0, 0, 1.0], width, height, fx=0.9 * width)
            for eye in ([-17, -9, 4], [17, -9, 4], [17, 9, 4], [-17, 9, 4])[:views]]
    # each frame brings new vertex arrays (the people moved): offset them a little per frame
    frame = [0]

    def new_frame():
        frame[0] += 1
        dz = np.float32(1e-4 * (frame[0] % 2))
        ms = [RenderMesh(v + dz, f, color=c) for (v, f), c in zip(meshes[:-1], colors[:-1])]
        renderer.set_static_meshes([RenderMesh(*meshes[-1], color=colors[-1])])
        return renderer.render_views(cams, ms)

    per_view_s = _median_seconds(new_frame, repeats=repeats) / len(cams)
    bare_scene, bare_renderer = renderer.bare_pyrender(cams[0])

    def bare(antialias):
        # the bare call under the same multisampling setting as the Renderer (a fair ratio),
        # and pyrender's own default (4x MSAA) for reference
        with _multisampling(renderer._pyrender, antialias):
            bare_renderer.render(bare_scene)

    bare_s = _median_seconds(lambda: bare(renderer.cfg.antialias), repeats=repeats)
    bare_msaa_s = _median_seconds(lambda: bare(True), repeats=repeats)
    renderer.close()
    return {
        "render_overhead": round(per_view_s / bare_s, 3),
        "render_view_ms": round(per_view_s * 1e3, 1),
        "render_bare_ms": round(bare_s * 1e3, 1),
        "render_bare_pyrender_default_msaa_ms": round(bare_msaa_s * 1e3, 1),
        "render_resolution": f"{width}x{height}",
        "render_views_per_frame": len(cams),
    }


def run_all() -> dict[str, object]:
    figures: dict[str, object] = {}
    figures.update(lidar_scan_efficiency())
    figures.update(raycaster_comparison())
    figures.update(depth_image_vs_raycast())
    figures.update(render_overhead())
    return figures


def main() -> None:
    for name, value in run_all().items():
        print(f"{name}: {value}")


if __name__ == "__main__":
    main()
