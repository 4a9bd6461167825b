"""`rig=random`: a rig drawn per sequence from the ranges of `rig.random` (sim.config.RandomRigConfig).

For sequence seed s, the Generator rng_for(s, "random_rig", random.seed_offset) draws, in order
(with `random.rig_seed` set, that seed replaces s: every sequence gets the same rig):
- the node count, uniform in `nodes` [min, max];
- the nodes' bearings around the capture area: evenly spaced from a uniform start angle, each
  jittered by up to +-30 % of the spacing (so no side of the area is left without a view);
- per node: its distance beyond the area's edge along its bearing (`distance_m`), its camera
  height (`height_m`), the point it aims at (uniform within `target_spread` of the area around its
  centre, at `target_height_m`), the image size (one of `resolutions`), the horizontal FOV
  (`hfov_deg`, giving fx = fy = (W / 2) / tan(hfov / 2)), the principal point (image centre +-
  `principal_jitter` of the size), lens distortion with probability `distortion_prob` (k1, k2, p1,
  p2 uniform in their ranges, k3 = 0; redrawn until the lens model is monotonic over the whole
  image, as any real lens is), and its LiDAR model (`lidar_models`: weights; `none` = no LiDAR),
  with that model's default settings.

The drawn nodes replace `rig.random` in the validated config, so meta.json records the rig itself.
`python -m sim.preview --layout rig=random seed=3` draws it (bird's-eye view).
"""
from __future__ import annotations

import math

import numpy as np

from sim.geometry import radial_slope
from sim.rng import rng_for


def _edge_point(bounds, bearing: float) -> np.ndarray:
    """Where the ray from the area's centre at `bearing` leaves the area rectangle (x, y)."""
    xmin, xmax, ymin, ymax = bounds
    c = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
    d = np.array([math.cos(bearing), math.sin(bearing)])
    hx, hy = (xmax - xmin) / 2, (ymax - ymin) / 2
    s = min(hx / abs(d[0]) if abs(d[0]) > 1e-12 else np.inf, hy / abs(d[1]) if abs(d[1]) > 1e-12 else np.inf)
    return c + s * d


def lens_is_monotonic(dist, width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> bool:
    """True when r (1 + k1 r^2 + k2 r^4) keeps increasing (slope > 0.2) out past the undistorted
    radius of the image's farthest corner: undistortion and the renderer's remap are then one-to-one."""
    k1, k2 = dist[0], dist[1]
    corner = max(math.hypot((u - cx) / fx, (v - cy) / fy) for u in (0, width - 1) for v in (0, height - 1))
    r = np.linspace(0.0, 4.0, 4001)
    f = r * (1 + k1 * r ** 2 + k2 * r ** 4)
    bad = np.flatnonzero(radial_slope(dist, r * r) <= 0.2)     # (k3 = 0 for a drawn lens)
    reach = f[bad[0]] if len(bad) else f[-1]
    # tangential terms move points by ~2 |p| r^2: a margin for them
    return reach > corner * 1.05 + 2 * (abs(dist[2]) + abs(dist[3])) * corner ** 2


def draw_random_nodes(rig, seed: int) -> list:
    """The nodes of sequence `seed`'s random rig (NodeConfigs, validated); of `rig.random.rig_seed`
    instead when that is set."""
    from sim.config import NodeConfig, build_dataclass

    r = rig.random
    rng = rng_for(seed if r.rig_seed is None else r.rig_seed, "random_rig", r.seed_offset)
    n = int(rng.integers(r.nodes[0], r.nodes[1] + 1))
    xmin, xmax, ymin, ymax = rig.bounds
    centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
    half = np.array([(xmax - xmin) / 2, (ymax - ymin) / 2])
    start = rng.uniform(0, 2 * math.pi)
    spacing = 2 * math.pi / n
    models = sorted(r.lidar_models)
    weights = np.array([float(r.lidar_models[m]) for m in models])
    weights = weights / weights.sum()
    nodes = []
    for i in range(n):
        bearing = start + i * spacing + rng.uniform(-0.3, 0.3) * spacing
        edge = _edge_point(rig.bounds, bearing)
        xy = edge + rng.uniform(*r.distance_m) * np.array([math.cos(bearing), math.sin(bearing)])
        z = rng.uniform(*r.height_m)
        target = np.r_[centre + rng.uniform(-1, 1, 2) * r.target_spread * half, rng.uniform(*r.target_height_m)]
        w, h = (int(v) for v in r.resolutions[int(rng.integers(len(r.resolutions)))])
        hfov = math.radians(rng.uniform(*r.hfov_deg))
        f = (w / 2) / math.tan(hfov / 2)
        cx = (w - 1) / 2 + rng.uniform(-1, 1) * r.principal_jitter * w
        cy = (h - 1) / 2 + rng.uniform(-1, 1) * r.principal_jitter * h
        dist = [0.0] * 5
        if rng.random() < r.distortion_prob:
            for _ in range(100):  # bounded: the all-zero lens is always monotonic
                dist = [rng.uniform(*r.k1), rng.uniform(*r.k2), rng.uniform(*r.p), rng.uniform(*r.p), 0.0]
                if lens_is_monotonic(dist, w, h, f, f, cx, cy):
                    break
            else:
                dist = [0.0] * 5
        model = models[int(rng.choice(len(models), p=weights))]
        node = {"name": f"node{i}", "position": [round(float(v), 6) for v in (*xy, z)],
                "target": [round(float(v), 6) for v in target],
                "camera": {"width": w, "height": h, "fx": round(f, 6), "fy": round(f, 6),
                           "cx": round(cx, 6), "cy": round(cy, 6), "dist": [round(float(d), 8) for d in dist]},
                "lidar": None if model == "none" else {"model": model}}
        nodes.append(build_dataclass(NodeConfig, node, f"rig.nodes[{i}]"))
    return nodes
