"""Static clutter: seeded, people-sized static objects (wall segments, poles, benches, chairs,
free-standing hoops, cabinets) around the walking area, as hard negatives for a person detector.

A scene option of any rig (`rig.clutter`, docs/configs.md): `count` objects are drawn from the
sequence seed in a band `band` metres beyond the edge of the bounds (people walk inside the bounds,
so nobody walks through them), at least `clear_radius` from every sensor node, so no object
swallows a LiDAR. `count: 0` (the default) draws nothing and leaves the scene as it was.
Light module (numpy only at import): sim.config composes ClutterConfig into RigConfig."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.rng import rng_for

CLUTTER_KINDS = ("wall", "pole", "bench", "chair", "hoop", "cabinet")
MAX_CLUTTER = 64


@dataclass
class ClutterConfig:
    count: int = 0                              # objects per scene; 0 = no clutter
    kinds: list[str] = field(default_factory=lambda: list(CLUTTER_KINDS))   # drawn uniformly
    band: list[float] = field(default_factory=lambda: [0.3, 3.0])   # m beyond the bounds' edge
    clear_radius: float = 0.8                   # m from each sensor node (x/y) to any object's footprint
    seed_offset: int = 0                        # another clutter layout for the same sequence seed

    def validate(self):
        if isinstance(self.count, bool) or not isinstance(self.count, int) or not 0 <= self.count <= MAX_CLUTTER:
            raise ValueError(f"count: must be an integer in [0, {MAX_CLUTTER}], got {self.count!r}")
        kinds = [self.kinds] if isinstance(self.kinds, str) else list(self.kinds)
        unknown = [k for k in kinds if k not in CLUTTER_KINDS]
        if unknown or not kinds:
            raise ValueError(f"kinds: unknown or empty {unknown or kinds}; known: {list(CLUTTER_KINDS)}")
        self.kinds = kinds
        band = list(self.band)
        # the scene's ground quad reaches 6 m beyond the bounds: clutter stands on it
        if len(band) != 2 or not 0.0 <= band[0] <= band[1] <= 5.0:
            raise ValueError(f"band: expected [low, high] m with 0 <= low <= high <= 5, got {self.band}")
        self.band = [float(b) for b in band]
        if not 0.0 <= self.clear_radius <= 10.0:
            raise ValueError(f"clear_radius: must be in [0, 10] m, got {self.clear_radius}")
        return self


def _place(rng, bounds, band):
    """A point in the band around the bounds (uniform over the band's area, by rejection), and the
    outward normal's yaw of the nearest side; None after 200 failed tries."""
    xmin, xmax, ymin, ymax = bounds
    lo, hi = band
    for _ in range(200):
        x = rng.uniform(xmin - hi, xmax + hi)
        y = rng.uniform(ymin - hi, ymax + hi)
        dx = max(xmin - x, 0.0, x - xmax)
        dy = max(ymin - y, 0.0, y - ymax)
        d = float(np.hypot(dx, dy))
        if not lo <= d <= hi or d == 0.0:
            continue
        side = float(np.arctan2(np.sign(y - np.clip(y, ymin, ymax)), np.sign(x - np.clip(x, xmin, xmax))))
        return x, y, side
    return None


def _posed(mesh, yaw, x, y):
    import trimesh

    mesh.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1]))
    mesh.apply_translation([x, y, 0.0])
    return mesh


def _box(extents, center):
    import trimesh

    return trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(center))


def _object(kind, rng):
    """(trimesh in its own frame: footprint centred on the origin, standing on z = 0, long side
    along x; colour). Sizes are person-like where the kind allows, so they are hard negatives."""
    import trimesh

    if kind == "wall":
        length, height, thick = rng.uniform(1.0, 4.0), rng.uniform(1.2, 3.0), rng.uniform(0.08, 0.25)
        return _box([length, thick, height], [0, 0, height / 2]), (0.80, 0.80, 0.76)
    if kind == "pole":
        r, height = rng.uniform(0.04, 0.2), rng.uniform(1.4, 3.5)
        pole = trimesh.creation.cylinder(radius=r, height=height)
        pole.apply_translation([0, 0, height / 2])
        return pole, (0.3, 0.3, 0.33)
    if kind == "bench":
        length, seat_h = rng.uniform(1.2, 3.0), rng.uniform(0.4, 0.5)
        parts = [_box([length, 0.4, 0.05], [0, 0, seat_h])]
        parts += [_box([0.06, 0.36, seat_h - 0.02], [dx, 0, (seat_h - 0.02) / 2])
                  for dx in (-length / 2 + 0.1, length / 2 - 0.1)]
        if rng.uniform() < 0.5:    # a backrest
            parts.append(_box([length, 0.05, 0.45], [0, 0.18, seat_h + 0.25]))
        return trimesh.util.concatenate(parts), (0.45, 0.30, 0.18)
    if kind == "chair":
        s, seat_h, back = rng.uniform(0.4, 0.55), rng.uniform(0.42, 0.5), rng.uniform(0.4, 0.6)
        parts = [_box([s, s, 0.05], [0, 0, seat_h]), _box([s, 0.05, back], [0, s / 2, seat_h + back / 2])]
        parts += [_box([0.04, 0.04, seat_h], [dx, dy, seat_h / 2])
                  for dx in (-s / 2 + 0.03, s / 2 - 0.03) for dy in (-s / 2 + 0.03, s / 2 - 0.03)]
        return trimesh.util.concatenate(parts), (0.2, 0.25, 0.45)
    if kind == "hoop":
        # a free-standing practice hoop: base, pole, backboard, rim at 2.4-3.05 m
        rim_h = rng.uniform(2.4, 3.05)
        base = _box([0.8, 0.6, 0.3], [0, 0, 0.15])
        pole = trimesh.creation.cylinder(radius=0.06, height=rim_h + 0.6)
        pole.apply_translation([0, 0, (rim_h + 0.6) / 2])
        board = _box([1.2, 0.04, 0.8], [0, 0.5, rim_h + 0.3])
        arm = _box([0.08, 0.5, 0.08], [0, 0.25, rim_h + 0.3])
        rim = trimesh.creation.torus(major_radius=0.225, minor_radius=0.01)
        rim.apply_translation([0, 0.5 + 0.25, rim_h])
        return trimesh.util.concatenate([base, pole, arm, board, rim]), (0.6, 0.6, 0.62)
    # cabinet: a person-sized box (lockers, carts, stacked equipment)
    l, w, h = rng.uniform(0.4, 1.2), rng.uniform(0.3, 0.7), rng.uniform(0.8, 1.95)
    return _box([l, w, h], [0, 0, h / 2]), (0.55, 0.62, 0.60)


def build_clutter(cfg: ClutterConfig, bounds, seed: int, clear_xy=()) -> list:
    """The clutter of one scene as (name, trimesh, colour) triples; a pure function of (cfg, bounds,
    seed, clear_xy). Objects that find no free place in the band (clear of the bounds and the nodes)
    are left out, never put elsewhere."""
    out = []
    if cfg.count == 0:
        return out
    rng = rng_for(seed, "scene_clutter", cfg.seed_offset)
    clear = [tuple(map(float, c[:2])) for c in clear_xy]
    xmin, xmax, ymin, ymax = bounds
    for k in range(cfg.count):
        kind = cfg.kinds[int(rng.integers(len(cfg.kinds)))]
        mesh, color = _object(kind, rng)
        for _ in range(20):
            spot = _place(rng, bounds, cfg.band)
            if spot is None:
                break
            x, y, side = spot
            # walls and benches mostly run along the nearest side (a hall's walls, team benches),
            # the rest face any way
            along = kind in ("wall", "bench") and rng.uniform() < 0.7
            yaw = side + np.pi / 2 if along else rng.uniform(-np.pi, np.pi)
            posed = _posed(mesh.copy(), float(yaw), x, y)
            lo, hi = posed.bounds[0], posed.bounds[1]
            # no part of it inside the walking area (people would walk through it) or within
            # clear_radius of a node (x/y distance to its footprint box)
            outside = hi[0] <= xmin or lo[0] >= xmax or hi[1] <= ymin or lo[1] >= ymax
            if outside and all(np.hypot(max(lo[0] - cx, 0.0, cx - hi[0]), max(lo[1] - cy, 0.0, cy - hi[1]))
                               >= cfg.clear_radius for cx, cy in clear):
                out.append((f"clutter_{k}_{kind}", posed, color))
                break
    return out
