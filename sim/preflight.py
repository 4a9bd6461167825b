"""Pre-flight checks of what a config implies, before any work: rays and memory per frame, image
size, people that fit the area, sensors that see the capture area, AMASS files, disk space for
the frame count, worker count. `sim.config.load_config` checks each key on its own; these checks
combine keys (a rate times an integration time, a frame count times a frame's size), and each
stops with one line naming the key to change (a ConfigError) instead of a traceback, an
allocation of terabytes or a dataset of empty frames later on."""
from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np

from sim.config import ConfigError, SimConfig

FPS_RANGE = (0.1, 1000.0)          # frame period between 1 ms and 10 s
MAX_RAYS_PER_LIDAR = 5_000_000     # per frame: 20x a 128-channel spinning LiDAR (the defaults cast 5,000-60,000)
BYTES_PER_RAY = 100                # rays, hits and returns of one ray in memory (upper estimate)
MAX_IMAGE_SIDE = 16384             # the largest offscreen render target OpenGL drivers offer
STORED_BYTES_PER_RAY = 8           # on disk, a lower estimate (measured ~16: most rays hit the ground)
STORED_BYTES_PER_PIXEL = 0.3       # PNG RGB + depth, a lower estimate (measured ~0.6)
WORKER_BYTES = 1 << 30             # one worker process: anny model, scene, raycaster (~0.9 GB measured)
PERSON_HEIGHT_M = 1.7
MIN_PERSON_PX = 4.0                # a person nearer than this in pixels is not a camera label


def _gib(n: float) -> str:
    return f"{n / (1 << 30):,.1f} GiB"


def physical_memory() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not Linux
        return 1 << 40


def _rays(lcfg) -> tuple[float, float, str]:
    """(rays per frame, extra table bytes, the key that sets the count) of one LiDAR model config,
    computed from its keys (building the pattern would allocate what this check guards against)."""
    from sim.lidar import MID40_RATE_HZ

    if hasattr(lcfg, "channels"):  # spinning multi-line: channels x columns, whatever the time
        columns = max(1.0, round(lcfg.horizontal_fov_deg / lcfg.horizontal_resolution_deg))
        key = "channels" if lcfg.channels >= columns else "horizontal_resolution_deg"
        return float(lcfg.channels) * columns, 0.0, key
    if hasattr(lcfg, "rate_hz"):
        units = len(lcfg.unit_yaws()) if hasattr(lcfg, "unit_yaws") else 1
        rate = lcfg.rate_hz if lcfg.rate_hz is not None else MID40_RATE_HZ * units
        rays = rate * lcfg.integration_s
        table = 0.0
        if hasattr(lcfg, "rosette_step_rad"):  # one period of the rosette is cached per model
            from fractions import Fraction

            q = Fraction(lcfg.rosette_k).limit_denominator(10_000).denominator
            table = (2 * math.pi * q / lcfg.rosette_step_rad + rays / units) * 12.0
        key = "rate_hz" if lcfg.rate_hz is not None else "integration_s"
        if table > max(rays * BYTES_PER_RAY, 1 << 30):  # a period of a finer rosette dominates
            key = "rosette_step_rad"
        return rays, table, key
    return 0.0, 0.0, ""  # a model this check does not know: its own validate() is all there is


def _lidar_key(rig, i: int, key: str) -> str:
    node = rig.nodes[i]
    return f"rig.nodes[{i}].lidar.{key}" if isinstance(node.lidar, dict) else f"lidar.{key}"


def check_lidars(cfg: SimConfig) -> None:
    from sim.rigs import node_lidar_config

    total_bytes = 0.0
    worst = None
    for i in range(len(cfg.rig.nodes)):
        lcfg = node_lidar_config(cfg.rig, i, cfg.lidar)
        if lcfg is None:
            continue
        rays, table, key = _rays(lcfg)
        if not key:
            continue
        name = _lidar_key(cfg.rig, i, key)
        units = len(lcfg.unit_yaws()) if hasattr(lcfg, "unit_yaws") else 1
        if rays / units < 1:
            raise ConfigError(f"{name}: the {lcfg.model} LiDAR would cast {rays:.3g} rays per frame "
                              f"(integration_s {lcfg.integration_s:g} s); a frame needs at least one "
                              "ray per unit")
        if rays > MAX_RAYS_PER_LIDAR:
            raise ConfigError(f"{name}: {rays:.3g} rays per frame per LiDAR (at most "
                              f"{MAX_RAYS_PER_LIDAR:,}; the default sensors cast 5,000-60,000)")
        need = rays * BYTES_PER_RAY + table
        total_bytes += need
        worst = worst if worst and worst[1] >= need else (name, need)
    memory = physical_memory()
    if worst and total_bytes > memory / 2:
        raise ConfigError(f"{worst[0]}: the LiDARs need about {_gib(total_bytes)} of memory per frame; "
                          f"this machine has {_gib(memory)}")


def output_size(cfg: SimConfig, cam) -> tuple[int, int]:
    """Stored image size of a camera (as sim.render.Renderer.output_camera computes it)."""
    w, h = cfg.render.width, cfg.render.height
    if w is None and h is None:
        return int(round(cam.width * cfg.render.scale)), int(round(cam.height * cfg.render.scale))
    sx = w / cam.width if w is not None else h / cam.height
    sy = h / cam.height if h is not None else sx
    return (w if w is not None else int(round(cam.width * sx)),
            h if h is not None else int(round(cam.height * sy)))


def check_images(cfg: SimConfig, cameras) -> float:
    """Image size limits; returns the stored pixels per frame (all views)."""
    if not cfg.render.enabled:
        return 0.0
    pixels = 0.0
    for cam in cameras:
        w, h = output_size(cfg, cam)
        for key, side in (("width", w), ("height", h)):
            if side > MAX_IMAGE_SIDE:
                src = ("render.width" if cfg.render.width is not None else
                       "render.height" if cfg.render.height is not None else "render.scale")
                raise ConfigError(f"{src}: images of {w} x {h} px for camera {cam.name} "
                                  f"(at most {MAX_IMAGE_SIDE} px a side)")
            if side < 1:
                raise ConfigError(f"render.scale: images of {w} x {h} px for camera {cam.name}")
        pixels += float(w) * h
    memory = physical_memory()
    if pixels * 16 > memory / 2:  # RGBA + float depth + PNG buffers, per view
        raise ConfigError(f"render.width: {pixels:,.0f} pixels per frame need about "
                          f"{_gib(pixels * 16)} of memory; this machine has {_gib(memory)}")
    return pixels


def check_people_fit(cfg: SimConfig) -> None:
    from sim.rigs import scene_config_from_rig
    from sim.scene import _MAX_POSE_OFFSET, initial_positions

    scene = scene_config_from_rig(cfg.rig, cfg.fps, 1)
    w, h = scene.xmax - scene.xmin - 2 * scene.margin, scene.ymax - scene.ymin - 2 * scene.margin
    apart = scene.min_distance + 2 * _MAX_POSE_OFFSET + 0.4
    # at most the hexagonal packing of discs of diameter `apart` (plus a border row)
    bound = (w / apart + 1) * (h / (apart * math.sqrt(3) / 2) + 1)
    if cfg.rig.num_people > bound:
        raise ConfigError(f"rig.num_people: {cfg.rig.num_people} people {apart:.2f} m apart do not fit "
                          f"the {w:.1f} m x {h:.1f} m area inside rig.bounds (at most ~{int(bound)})")
    try:
        initial_positions(scene, cfg.seed)  # the scene's own placement, as it will run
    except ValueError as e:
        raise ConfigError(f"rig.{e}") from None


def _nearest_distance(point, bounds) -> float:
    """Distance from `point` to the capture volume (bounds x [0, 2] m)."""
    xmin, xmax, ymin, ymax = bounds
    p = np.asarray(point, dtype=np.float64)
    q = np.clip(p, [xmin, ymin, 0.0], [xmax, ymax, 2.0])
    return float(np.linalg.norm(p - q))


def check_sensors_reach(cfg: SimConfig, cameras) -> None:
    """Every camera sees a person as more than a few pixels, and every LiDAR can reach the area."""
    from sim.rigs import node_lidar_config, node_lidar_pose

    names = {n.name: i for i, n in enumerate(cfg.rig.nodes)}
    for cam in cameras:
        d = _nearest_distance(cam.center, cfg.rig.bounds)
        px = cam.K[1, 1] * PERSON_HEIGHT_M / max(d, 1e-6)
        if px < MIN_PERSON_PX:
            i = names.get(cam.name, 0)
            raise ConfigError(f"rig.nodes[{i}].position: camera {cam.name} is {d:,.0f} m from the capture "
                              f"area: a person there is {px:.2g} px tall")
    for i, node in enumerate(cfg.rig.nodes):
        lcfg = node_lidar_config(cfg.rig, i, cfg.lidar)
        if lcfg is None:
            continue
        noise = lcfg.noise
        reach = noise.hard_max_range_m
        if noise.enabled:  # the brightest surface (reflectivity 1) at normal incidence
            reach = min(reach, noise.max_range_m * math.sqrt(1.0 / noise.reference_reflectivity))
        d = _nearest_distance(node_lidar_pose(node)[:3, 3], cfg.rig.bounds)
        if d > reach:
            key = "lidar_pose" if node.lidar_pose is not None else "position"
            raise ConfigError(f"rig.nodes[{i}].{key}: LiDAR {node.name} is {d:,.0f} m from the capture area, "
                              f"beyond its {reach:.0f} m range: it would record 0 points")


def check_amass(cfg: SimConfig) -> None:
    if getattr(cfg.motion, "source", None) != "amass":
        return
    from sim.motion.amass import load_amass

    for i, f in enumerate(cfg.motion.amass_files):
        key = f"motion.amass_files[{i}]"
        if not Path(f).is_file():
            raise ConfigError(f"{key}: {f}: {'is a folder' if Path(f).is_dir() else 'not found'}")
        try:
            load_amass(f, cfg.motion.amass_pelvis_height)
        except (ValueError, OSError, EOFError) as e:
            raise ConfigError(f"{key}: {' '.join(str(e).split())}") from None


def _existing_parent(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_disk(cfg: SimConfig, out, rays_per_frame: float, pixels_per_frame: float) -> None:
    per_frame = rays_per_frame * STORED_BYTES_PER_RAY + pixels_per_frame * STORED_BYTES_PER_PIXEL + 1024
    need = per_frame * cfg.frames
    where = _existing_parent(Path(out))
    try:
        usage = shutil.disk_usage(where)
    except OSError:
        return  # prepare_output reports an unusable out= with its reason
    if usage.total == 0:  # a pseudo file system (/proc): prepare_output reports it
        return
    free = usage.free
    if need > free:
        raise ConfigError(f"frames: {cfg.frames:,} frames need at least {_gib(need)} on disk; "
                          f"{_gib(free)} free under {where}")


def check_workers(cfg: SimConfig, workers: int) -> None:
    memory = physical_memory()
    if workers > 1 and workers * WORKER_BYTES > memory:
        raise ConfigError(f"output.workers: {workers:,} worker processes need about "
                          f"{_gib(workers * WORKER_BYTES)} of memory (~1 GiB each); this machine has "
                          f"{_gib(memory)} and {os.cpu_count()} cores")


def preflight(cfg: SimConfig, out=None, workers: int | None = None) -> None:
    """All checks above; raises ConfigError naming the key. Cheap (no simulation)."""
    from sim.rigs import build_cameras, node_lidar_config

    lo, hi = FPS_RANGE
    if not lo <= cfg.fps <= hi:
        raise ConfigError(f"fps: {cfg.fps:g} frames/s; must be between {lo:g} and {hi:g} "
                          "(a frame period between 1 ms and 10 s)")
    check_workers(cfg, workers or cfg.output.workers)
    check_lidars(cfg)
    cameras = build_cameras(cfg.rig)
    pixels = check_images(cfg, cameras)
    check_people_fit(cfg)
    check_sensors_reach(cfg, cameras)
    check_amass(cfg)
    rays = sum(_rays(c)[0] for c in (node_lidar_config(cfg.rig, i, cfg.lidar)
                                      for i in range(len(cfg.rig.nodes))) if c is not None)
    check_disk(cfg, cfg.out if out is None else out, rays, pixels)
