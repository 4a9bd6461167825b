"""SceneSequence: people (anny avatars + motion) on a planned, collision-free set of paths inside
the scene bounds, plus static props. `frame(i)` is a pure function of (configs, seed, i).

The constructor plans everything that couples people or frames, cheaply and up front: 2D paths,
headings, speeds, gait phases and the action schedule for all `num_frames`, by a deterministic
step-by-step simulation at the scene rate (steer to a goal, turn-rate and acceleration limits, a
move that would bring two people closer than the planning spacing or leave the bounds is
refused: the person stops and picks a new goal). Frames only pose bodies from that plan.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.avatars import AvatarConfig, build_avatars
from sim.clutter import ClutterConfig, build_clutter
from sim.motion.clip import LIBRARY_ACTIONS, LOCOMOTION_ACTIONS, MotionConfig
from sim.motion.library import (BodyDims, BodyPose, Style, body_pose, phase_rate, place_pose,
                                stack_bodies, stack_styles, stance_touchdown, take_rows)
from sim.motion.retarget import global_rotations
from sim.geometry import from_box_frame, rotation_z, to_box_frame
from sim.motion.rotations import slerp_matrices
from sim.rng import rng_for

PROP_KINDS = ("hoop", "benches", "walls", "equipment")
_GAIT_ACTIONS = ("walk", "run", "dribble", "turn")
# Largest pelvis offset a library action puts between the pelvis and the planned path point
# (defend sway, squat shift back, the hips around the pelvis pivot): the planner keeps that
# much extra spacing per person.
_MAX_POSE_OFFSET = 0.16


@dataclass
class SceneConfig:
    num_people: int = 10
    num_frames: int = 300
    fps: float = 10.0
    # Basketball court, 28 x 15 m, centred on the origin.
    xmin: float = -14.0
    xmax: float = 14.0
    ymin: float = -7.5
    ymax: float = 7.5
    margin: float = 0.5            # people keep this far inside the bounds
    min_distance: float = 0.6      # minimum pelvis-centre distance between two people (m)
    props: list[str] = field(default_factory=lambda: ["hoop", "benches"])
    ground: bool = True
    ground_color: tuple[float, float, float] = (0.76, 0.60, 0.42)
    # seeded static clutter around the bounds (sim/clutter.py; rig.clutter); clear_xy: sensor
    # node positions (x, y) the clutter keeps clear of
    clutter: ClutterConfig = field(default_factory=ClutterConfig)
    clear_xy: list = field(default_factory=list)

    def __post_init__(self):
        self.validate()

    def validate(self):
        if self.num_people < 0:
            raise ValueError(f"num_people: must be >= 0, got {self.num_people}")
        if self.num_frames < 1:
            raise ValueError(f"num_frames: must be >= 1, got {self.num_frames}")
        if not self.fps > 0:
            raise ValueError(f"fps: must be > 0, got {self.fps}")
        if not (self.xmax - self.xmin > 2 * self.margin
                and self.ymax - self.ymin > 2 * self.margin):
            raise ValueError("xmin/xmax/ymin/ymax: bounds must be larger than twice the margin")
        if self.min_distance <= 0:
            raise ValueError(f"min_distance: must be > 0, got {self.min_distance}")
        props = [self.props] if isinstance(self.props, str) else list(self.props)
        props = [p for p in props if p != "none"]
        unknown = [p for p in props if p not in PROP_KINDS]
        if unknown:
            raise ValueError(f"props: unknown {unknown}; known: {PROP_KINDS} or 'none'")
        self.props = props
        if isinstance(self.clutter, dict):
            self.clutter = ClutterConfig(**self.clutter)
        self.clutter.validate()


@dataclass
class StaticMesh:
    name: str
    vertices: np.ndarray   # (n, 3) float32 world
    faces: np.ndarray      # (m, 3) int32
    color: np.ndarray      # (3,) float32 RGB in [0, 1]


@dataclass
class SceneFrame:
    index: int
    time: float
    person_ids: np.ndarray   # (P,) int64
    vertices: np.ndarray     # (P, V, 3) float32
    faces: np.ndarray        # (F, 3) int32
    vertex_part: np.ndarray  # (V,) int16, sim.avatars.PART_NAMES
    joints15: np.ndarray     # (P, 15, 3) float32
    coco17: np.ndarray       # (P, 17, 3) float32
    colors: np.ndarray       # (P, 3) float32
    actions: list[str]
    props: list[StaticMesh]


# ---------------------------------------------------------------------------------------------
# Props

def _mesh(name, tm, color) -> StaticMesh:
    return StaticMesh(name=name, vertices=np.asarray(tm.vertices, dtype=np.float32),
                      faces=np.asarray(tm.faces, dtype=np.int32),
                      color=np.asarray(color, dtype=np.float32))


def _box(extents, center):
    import trimesh

    return trimesh.creation.box(extents=extents,
                                transform=trimesh.transformations.translation_matrix(center))


def build_props(cfg: SceneConfig, seed: int = 0) -> list[StaticMesh]:
    """Ground quad plus the configured props, with regulation-like sizes, then the clutter drawn
    from `seed` (none unless cfg.clutter.count > 0)."""
    import trimesh

    props = []
    if cfg.ground:
        pad = 6.0
        x0, x1, y0, y1 = cfg.xmin - pad, cfg.xmax + pad, cfg.ymin - pad, cfg.ymax + pad
        verts = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=np.float32)
        props.append(StaticMesh("ground", verts, np.array([[0, 1, 2], [0, 2, 3]], np.int32),
                                np.asarray(cfg.ground_color, np.float32)))
    cy = (cfg.ymin + cfg.ymax) / 2
    if "hoop" in cfg.props:
        # Backboard 1.8 x 1.05 m, lower edge 2.90 m, 1.2 m in from the baseline; rim 3.05 m high,
        # 0.45 m across, 0.15 m in front of the board; pole 1 m behind the baseline.
        for k, (base, inward) in enumerate(((cfg.xmin, 1.0), (cfg.xmax, -1.0))):
            board_x = base + inward * 1.2
            pole_x = base - inward * 1.0
            pole = trimesh.creation.cylinder(radius=0.1, height=3.5)
            pole.apply_translation([pole_x, cy, 1.75])
            arm = _box([abs(board_x - pole_x), 0.12, 0.12], [(board_x + pole_x) / 2, cy, 3.3])
            board = _box([0.05, 1.8, 1.05], [board_x, cy, 2.9 + 0.525])
            rim = trimesh.creation.torus(major_radius=0.225, minor_radius=0.01)
            rim.apply_translation([board_x + inward * (0.15 + 0.225), cy, 3.05])
            props.append(_mesh(f"hoop_pole_{k}", trimesh.util.concatenate([pole, arm]),
                               (0.25, 0.25, 0.28)))
            props.append(_mesh(f"hoop_board_{k}", board, (0.95, 0.95, 0.95)))
            props.append(_mesh(f"hoop_rim_{k}", rim, (0.90, 0.35, 0.05)))
    if "benches" in cfg.props:
        # Two 4 m team benches, 0.45 m seat height, 1.5 m outside the sideline.
        for k, x in enumerate((-3.0, 3.0)):
            y = cfg.ymax + 1.5
            seat = _box([4.0, 0.4, 0.05], [x + (cfg.xmin + cfg.xmax) / 2, y, 0.425])
            legs = [_box([0.06, 0.36, 0.4], [x + (cfg.xmin + cfg.xmax) / 2 + dx, y, 0.2])
                    for dx in (-1.9, 0.0, 1.9)]
            props.append(_mesh(f"bench_{k}", trimesh.util.concatenate([seat] + legs),
                               (0.45, 0.30, 0.18)))
    if "walls" in cfg.props:
        # Hall walls 4 m outside the bounds, 6 m high, 0.2 m thick.
        pad, h, th = 4.0, 6.0, 0.2
        x0, x1, y0, y1 = cfg.xmin - pad, cfg.xmax + pad, cfg.ymin - pad, cfg.ymax + pad
        walls = [([x1 - x0 + th, th, h], [(x0 + x1) / 2, y0, h / 2]),
                 ([x1 - x0 + th, th, h], [(x0 + x1) / 2, y1, h / 2]),
                 ([th, y1 - y0, h], [x0, (y0 + y1) / 2, h / 2]),
                 ([th, y1 - y0, h], [x1, (y0 + y1) / 2, h / 2])]
        for k, (ext, c) in enumerate(walls):
            props.append(_mesh(f"wall_{k}", _box(ext, c), (0.82, 0.82, 0.78)))
    if "equipment" in cfg.props:
        # Operating-room clutter (MVOR-like), just outside the walking area so nobody walks through
        # it: an instrument table, an anaesthesia cart, a monitor on a pole, and a surgical lamp
        # hanging 2.1 m above the room centre, which occludes ceiling-mounted views.
        cx = (cfg.xmin + cfg.xmax) / 2
        table = _box([1.2, 0.6, 0.05], [cfg.xmax + 0.8, cy, 0.9])
        table_legs = [_box([0.05, 0.05, 0.88], [cfg.xmax + 0.8 + dx, cy + dy, 0.44])
                      for dx in (-0.55, 0.55) for dy in (-0.25, 0.25)]
        props.append(_mesh("instrument_table", trimesh.util.concatenate([table] + table_legs),
                           (0.75, 0.78, 0.80)))
        props.append(_mesh("anaesthesia_cart", _box([0.7, 0.7, 1.5], [cfg.xmin - 0.7, cfg.ymax - 0.2, 0.75]),
                           (0.55, 0.65, 0.60)))
        pole = trimesh.creation.cylinder(radius=0.03, height=1.8)
        pole.apply_translation([cfg.xmin - 0.6, cfg.ymin + 0.3, 0.9])
        screen = _box([0.1, 0.55, 0.4], [cfg.xmin - 0.6, cfg.ymin + 0.3, 1.75])
        props.append(_mesh("monitor", trimesh.util.concatenate([pole, screen]), (0.2, 0.2, 0.22)))
        lamp = trimesh.creation.cylinder(radius=0.35, height=0.12)
        lamp.apply_translation([cx + 0.3, cy, 2.1])
        arm = trimesh.creation.cylinder(radius=0.03, height=0.9)
        arm.apply_translation([cx + 0.3, cy, 2.6])
        props.append(_mesh("surgical_lamp", trimesh.util.concatenate([lamp, arm]), (0.9, 0.9, 0.85)))
    bounds = (cfg.xmin, cfg.xmax, cfg.ymin, cfg.ymax)
    for name, tm, color in build_clutter(cfg.clutter, bounds, seed, cfg.clear_xy):
        props.append(_mesh(name, tm, color))
    return props


# ---------------------------------------------------------------------------------------------
# Planning

@dataclass
class _Plan:
    xy: np.ndarray          # (N, T, 2) path points
    heading: np.ndarray     # (N, T)
    speed: np.ndarray       # (N, T) realised path speed (m/s)
    gait_speed: np.ndarray  # (N, T) smoothed speed setting the stride geometry
    phase: np.ndarray       # (N, T) gait phase (cycles)
    action: np.ndarray      # (N, T) index into the action list
    action_start: np.ndarray  # (N, T) start frame of the current action segment
    prev_action: np.ndarray   # (N, T) previous segment's action (-1 if none)
    prev_start: np.ndarray    # (N, T) previous segment's start frame


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _root_yaw(root: np.ndarray) -> np.ndarray:
    """World yaw of the body's forward axis (canonical +z) for root rotations (T, 3, 3)."""
    forward = root[:, :, 2]
    return np.arctan2(forward[:, 1], forward[:, 0])


def initial_positions(cfg: SceneConfig, seed: int):
    """Start points (N, 2) and headings (N,) of the people, well apart inside the bounds."""
    lo = np.array([cfg.xmin + cfg.margin, cfg.ymin + cfg.margin])
    hi = np.array([cfg.xmax - cfg.margin, cfg.ymax - cfg.margin])
    apart = cfg.min_distance + 2 * _MAX_POSE_OFFSET + 0.4
    rng = rng_for(seed, "scene_start")
    N = cfg.num_people
    pos = np.zeros((N, 2))
    for i in range(N):
        for _ in range(2000):
            p = rng.uniform(lo, hi)
            if i == 0 or np.min(np.linalg.norm(pos[:i] - p, axis=1)) >= apart:
                pos[i] = p
                break
        else:
            raise ValueError(f"num_people: cannot place {N} people {apart:.2f} m apart inside "
                             f"the bounds; enlarge the bounds or use fewer people")
    return pos, rng.uniform(-np.pi, np.pi, N)


class _Planner:
    def __init__(self, cfg: SceneConfig, mcfg: MotionConfig, action_weights, bodies, styles,
                 seed, actions):
        self.cfg, self.mcfg, self.bodies, self.styles = cfg, mcfg, bodies, styles
        self.action_weights = action_weights
        self.seed, self.actions = seed, actions
        self.lo = np.array([cfg.xmin + cfg.margin, cfg.ymin + cfg.margin])
        self.hi = np.array([cfg.xmax - cfg.margin, cfg.ymax - cfg.margin])
        self.spacing = cfg.min_distance + 2 * _MAX_POSE_OFFSET
        cy = (cfg.ymin + cfg.ymax) / 2
        self.hoops = np.array([[cfg.xmin + 1.575, cy], [cfg.xmax - 1.575, cy]]) \
            if "hoop" in cfg.props else None

    def _initial_positions(self, N):
        return initial_positions(self.cfg, self.seed)

    def _schedule(self, i, T):
        """Per-frame action index and segment starts for person i."""
        rng = rng_for(self.seed, "scene_actions", i)
        names = list(self.action_weights)
        w = np.array([self.action_weights[n] for n in names], dtype=np.float64)
        w /= w.sum()
        action = np.zeros(T, np.int64)
        start = np.zeros(T, np.int64)
        prev = np.full(T, -1, np.int64)
        prev_start = np.zeros(T, np.int64)
        k, last, last_start = 0, -1, 0
        segments = []
        while k < T:
            n = max(1, int(round(rng.uniform(*self.mcfg.action_duration) * self.cfg.fps)))
            a = self.actions.index(names[rng.choice(len(names), p=w)])
            action[k:k + n], start[k:k + n] = a, k
            prev[k:k + n], prev_start[k:k + n] = last, last_start
            segments.append((k, n, a))
            last, last_start = a, k
            k += n
        speeds = []
        for _, n, a in segments:
            name = self.actions[a]
            rngv = {"walk": self.mcfg.walk_speed, "run": self.mcfg.run_speed,
                    "dribble": self.mcfg.dribble_speed}.get(name)
            speeds.append(rng.uniform(*rngv) if rngv else 0.0)
        desired = np.zeros(T)
        for (k0, n, _), v in zip(segments, speeds):
            desired[k0:k0 + n] = v
        # 'turn': a turn of 90-200 deg to a random side, then stepping in place.
        turn_dir = (np.where(rng.uniform(size=T) < 0.5, -1.0, 1.0)
                    * np.radians(rng.uniform(90, 200, size=T)))[start]
        return action, start, prev, prev_start, desired, turn_dir

    def plan(self, root_motion=None) -> _Plan:
        """Simulate all paths. root_motion = (steps (N, T, 2) forward/left per frame, turns
        (N, T)) replays recorded root motion (AMASS) instead of steering to goals."""
        cfg = self.cfg
        N, T, dt = cfg.num_people, cfg.num_frames, 1.0 / cfg.fps
        xy = np.zeros((N, T, 2))
        heading = np.zeros((N, T))
        speed = np.zeros((N, T))
        phase = np.zeros((N, T))
        sched = [self._schedule(i, T) for i in range(N)]
        action = np.array([s[0] for s in sched]).reshape(N, T)
        start = np.array([s[1] for s in sched]).reshape(N, T)
        prev = np.array([s[2] for s in sched]).reshape(N, T)
        prev_start = np.array([s[3] for s in sched]).reshape(N, T)
        desired = np.array([s[4] for s in sched]).reshape(N, T)
        turn_dir = np.array([s[5] for s in sched]).reshape(N, T)
        if N == 0:
            return _Plan(xy, heading, speed, speed.copy(), phase, action, start, prev,
                         prev_start)
        pos, head = self._initial_positions(N)
        goal_rng = [rng_for(self.seed, "scene_goals", i) for i in range(N)]
        goals = np.array([g.uniform(self.lo, self.hi) for g in goal_rng])
        v = np.zeros(N)
        avoid = np.zeros(N, dtype=np.int64)
        gait_speed = np.zeros((N, T))
        vg = np.zeros(N)
        ph = np.array([rng_for(self.seed, "scene_phase", i).uniform() for i in range(N)])
        for k in range(T):
            xy[:, k], heading[:, k], speed[:, k], phase[:, k] = pos, head, v, ph
            if k == T - 1:
                break
            names = [self.actions[a] for a in action[:, k]]
            new_head = head.copy()
            target_v = np.zeros(N)
            if root_motion is not None:
                steps, turns = root_motion
                step = from_box_frame(steps[:, k], head)        # body-frame (forward, left) steps
                # A refused person keeps turning away for a while (avoid[i] frames).
                new_head = head + turns[:, k] + np.where(avoid > 0, np.radians(90) * dt, 0.0)
                avoid = np.maximum(avoid - 1, 0)
                new_v = np.linalg.norm(step, axis=1) / dt
            for i, name in enumerate(names):
                if root_motion is not None:
                    break
                if name in LOCOMOTION_ACTIONS:
                    d = goals[i] - pos[i]
                    if np.linalg.norm(d) < 1.0:
                        goals[i] = goal_rng[i].uniform(self.lo, self.hi)
                        d = goals[i] - pos[i]
                    rate = np.radians(75 if name == "run" else 100)
                    err = _wrap(np.arctan2(d[1], d[0]) - head[i])
                    new_head[i] = head[i] + np.clip(err, -rate * dt, rate * dt)
                    # Slow down while turning sharply, like people do.
                    target_v[i] = desired[i, k] * max(0.3, np.cos(min(abs(err), np.pi / 2)))
                elif name == "turn":
                    rate = np.radians(70) * dt
                    done = (k - start[i, k]) * rate
                    new_head[i] = head[i] + np.sign(turn_dir[i, k]) * \
                        np.clip(abs(turn_dir[i, k]) - done, 0.0, rate)
                elif name in ("shoot", "defend") and (self.hoops is not None or N > 1):
                    # Shooters face the nearest hoop, defenders the nearest other player.
                    if name == "shoot" and self.hoops is not None:
                        target = self.hoops[np.argmin(np.linalg.norm(self.hoops - pos[i], axis=1))]
                    else:
                        d = np.linalg.norm(pos - pos[i], axis=1)
                        d[i] = np.inf
                        target = pos[np.argmin(d)]
                    d = target - pos[i]
                    err = _wrap(np.arctan2(d[1], d[0]) - head[i])
                    # Re-face during the first second of the action only (the feet pivot).
                    if k - start[i, k] < cfg.fps:
                        rate = np.radians(90) * dt
                        new_head[i] = head[i] + np.clip(err, -rate, rate)
            if root_motion is None:
                accel = np.where(target_v > v, 2.5, 5.0) * dt
                new_v = v + np.clip(target_v - v, -accel, accel)
                step = new_v[:, None] * np.stack([np.cos(new_head), np.sin(new_head)], -1) * dt
            cand = pos + step
            moved = np.linalg.norm(step, axis=1) > 0
            # Refuse moves that leave the bounds or come too close; stopping is always safe
            # because the previous positions satisfied the spacing.
            refused = moved & (np.any(cand < self.lo, axis=1) | np.any(cand > self.hi, axis=1))
            cand[refused] = pos[refused]
            while True:
                diff = cand[:, None] - cand[None]
                dist = np.linalg.norm(diff, axis=-1) + np.eye(N) * 1e9
                close = dist < self.spacing
                bad = np.any(close, axis=1) & moved & ~refused
                if not bad.any():
                    break
                cand[bad] = pos[bad]
                refused |= bad
            for i in np.flatnonzero(refused):
                goals[i] = goal_rng[i].uniform(self.lo, self.hi)
                avoid[i] = int(round(cfg.fps))
            new_v[refused] = 0.0
            realised = np.linalg.norm(cand - pos, axis=1) / dt
            # Stride geometry follows the path speed with a 0.3 s lag (no instant stride change
            # when a move is refused).
            vg = vg + (realised - vg) * min(1.0, dt / 0.3)
            rates = np.array([float(phase_rate(names[i], realised[i], self.bodies[i],
                                               self.styles[i], vg[i])) for i in range(N)])
            ph = ph + rates * dt
            pos, head, v = cand, new_head, new_v
            speed[:, k + 1] = realised
            gait_speed[:, k + 1] = vg
        # speed[:, k] is the speed used to reach frame k; the gait pose at k uses it.
        return _Plan(xy, heading, speed, gait_speed, phase, action, start, prev, prev_start)


# ---------------------------------------------------------------------------------------------
# The sequence

class SceneSequence:
    """People and props of one simulated scene; `frame(i)` for 0 <= i < num_frames."""

    def __init__(self, scene_cfg: SceneConfig | None = None, avatar_cfg: AvatarConfig | None = None,
                 motion_cfg: MotionConfig | None = None, seed: int = 0):
        self.cfg = scene_cfg or SceneConfig()
        self.avatar_cfg = avatar_cfg or AvatarConfig()
        self.motion_cfg = motion_cfg or MotionConfig()
        self.seed = int(seed)
        N = self.cfg.num_people
        initial_positions(self.cfg, self.seed)   # fail fast, before building bodies
        self.avatars = build_avatars(self.avatar_cfg, N, self.seed)
        self.bodies = [BodyDims.from_avatars(self.avatars, i) for i in range(N)]
        self.styles = [Style.sample(rng_for(self.seed, "motion_style", i)) for i in range(N)]
        self._stacked_bodies = stack_bodies(self.bodies)
        self._stacked_styles = stack_styles(self.styles)
        self.person_ids = np.arange(N, dtype=np.int64)
        self.colors = self.avatars.phenotypes.shirt.astype(np.float32)
        self.vertex_colors = self.avatars.vertex_colors()   # (P, V, 3) shirt/trousers/skin/shoes
        self.props = build_props(self.cfg, self.seed)
        self.actions = list(LIBRARY_ACTIONS)
        self._clips = []
        self._action_weights = dict(self.motion_cfg.action_weights)
        if self.motion_cfg.source == "amass":
            self._load_amass()
        root_motion = self._amass_root_motion() if self._clips else None
        self.plan = _Planner(self.cfg, self.motion_cfg, self._action_weights, self.bodies,
                             self.styles, self.seed, self.actions).plan(root_motion)

    def _load_amass(self):
        """AMASS clips, looped, one per person with its own start frame. Their root motion is
        dead-reckoned in each body's own frame (forward / sideways step and yaw change per
        frame), scaled to the avatar, and replayed from the person's planned start under the
        planner's bounds and spacing rules (see docs/motion.md)."""
        from sim.motion.amass import load_amass
        from sim.motion.resample import resample
        from sim.motion.retarget import global_rotations

        self._clips = [resample(load_amass(f, self.motion_cfg.amass_pelvis_height), self.cfg.fps)
                       for f in self.motion_cfg.amass_files]
        rng = rng_for(self.seed, "amass_assign")
        N = self.cfg.num_people
        self._clip_of = rng.integers(len(self._clips), size=N)
        self._clip_start = rng.integers(0, 1 << 30, size=N)
        self._clip_yaw = [_root_yaw(c.rotations[:, 0]) for c in self._clips]
        self._clip_scale = np.array([self.avatars.pelvis_height[p] /
                                     self._clips[self._clip_of[p]].source_pelvis_height
                                     for p in range(N)])
        # One vertical offset per person and clip puts its lowest foot contact on the ground.
        self._clip_z0 = np.zeros(N)
        for p in range(N):
            clip = self._clips[self._clip_of[p]]
            z = self._clip_pelvis_z(p, np.arange(clip.num_frames))
            idx = np.full(clip.num_frames, p)
            piv = self.avatars.pivots(global_rotations(clip.rotations),
                                      np.c_[np.zeros((clip.num_frames, 2)), z], idx)
            self._clip_z0[p] = -self.avatars.ground_gap(piv, idx).min()
        self._action_weights = {"idle": 1.0}   # labels come from the clip names

    def _clip_pelvis_z(self, p, k):
        clip = self._clips[self._clip_of[p]]
        return self.avatars.pelvis_height[p] + self._clip_scale[p] * (
            clip.trans[k, 2] - clip.source_pelvis_height)

    def _amass_root_motion(self):
        """Per person and frame: the clip's step (forward, left) in its body frame, scaled to the
        avatar, and its yaw change; zero across the loop seam."""
        N, T = self.cfg.num_people, self.cfg.num_frames
        steps = np.zeros((N, T, 2))
        turns = np.zeros((N, T))
        for p in range(N):
            clip, yaw = self._clips[self._clip_of[p]], self._clip_yaw[self._clip_of[p]]
            k = (self._clip_start[p] + np.arange(T)) % clip.num_frames
            k1 = k + 1
            seam = k1 >= clip.num_frames
            k1 = np.where(seam, k, k1)
            d = clip.trans[k1, :2] - clip.trans[k, :2]
            steps[p] = to_box_frame(d, yaw[k]) * self._clip_scale[p]
            turns[p] = _wrap(yaw[k1] - yaw[k])
        return steps, turns

    def __len__(self):
        return self.cfg.num_frames

    @property
    def num_frames(self) -> int:
        return self.cfg.num_frames

    @property
    def faces(self) -> np.ndarray:
        return self.avatars.faces

    def _planted_feet(self, p, i, action):
        """(1, 2, 2) body-frame (forward, left) at frame i of each foot's contact point: where
        it touched down for its current stance, or for the stance it just left when swinging.
        Found from the planned phase, path and heading (NaN: touched down in another action)."""
        plan = self.plan
        out = np.full((1, 2, 2), np.nan)
        if action not in _GAIT_ACTIONS:
            return out
        body, style = self.bodies[p], self.styles[p]
        ph = plan.phase[p, :i + 1]
        for k, (offset, side) in enumerate(((0.0, 1.0), (0.5, -1.0))):
            psi = (ph[i] + offset) % 1.0
            touch = ph[i] - psi                       # phase value at this cycle's touchdown
            if touch < ph[0]:
                # Touched down before the sequence started: the contact is where the gait put
                # the foot at frame 0 (if it was in stance then).
                psi0 = (ph[0] + offset) % 1.0
                beta0, half0, lat = stance_touchdown(plan.gait_speed[p, 0], body, style, action)
                if psi0 >= beta0 or self.actions[plan.action[p, 0]] != action:
                    continue
                j0, w, fwd = 0, 0.0, float(half0 * (1 - 2 * psi0 / beta0))
            else:
                j = int(np.searchsorted(ph, touch, side="left"))
                f = 0.0 if j == 0 else \
                    j - 1 + (touch - ph[j - 1]) / max(ph[j] - ph[j - 1], 1e-12)
                j0 = int(np.floor(f))
                w = f - j0
                if self.actions[plan.action[p, j0]] != action:
                    continue                          # touched down during another action
                v = plan.gait_speed[p, j0] * (1 - w) + plan.gait_speed[p, min(j0 + 1, i)] * w
                _, fwd, lat = stance_touchdown(v, body, style, action)
                fwd = float(fwd)
            j1 = min(j0 + 1, i)
            xy = plan.xy[p, j0] * (1 - w) + plan.xy[p, j1] * w
            head = plan.heading[p, j0] + w * _wrap(plan.heading[p, j1] - plan.heading[p, j0])
            world = from_box_frame(np.array([fwd, side * lat]), head, xy)
            out[0, k] = to_box_frame(world, plan.heading[p, i], plan.xy[p, i])
        return out

    def _library_poses(self, i) -> tuple[BodyPose, list[str]]:
        """Everyone's library body at frame i, one batched body_pose call per action; people in
        an action's first `blend_time` cross-fade from their previous action (slerp)."""
        plan, fps, N = self.plan, self.cfg.fps, self.cfg.num_people
        cur = plan.action[:, i]
        t_cur = (i - plan.action_start[:, i]) / fps
        blend = self.motion_cfg.blend_time
        fading = np.flatnonzero((plan.prev_action[:, i] >= 0) & (t_cur < blend))
        person = np.concatenate([np.arange(N), fading])
        action = np.concatenate([cur, plan.prev_action[fading, i]])
        t = np.concatenate([t_cur, (i - plan.prev_start[fading, i]) / fps])
        rot = np.zeros((len(person), 22, 3, 3))
        off = np.zeros((len(person), 3))
        for a in np.unique(action):
            rows = np.flatnonzero(action == a)
            who = person[rows]
            name = self.actions[a]
            plant = np.concatenate([self._planted_feet(p, i, name) for p in who])
            pose = body_pose(name, t[rows], plan.phase[who, i], plan.gait_speed[who, i],
                             take_rows(self._stacked_bodies, who),
                             take_rows(self._stacked_styles, who), plant=plant)
            rot[rows], off[rows] = pose.rotations, pose.offset
        rot_now, off_now = rot[:N], off[:N]
        if len(fading):
            w = t_cur[fading] / blend
            w = w * w * (3 - 2 * w)  # smoothstep
            old = np.arange(N, N + len(fading))
            rot_now[fading] = slerp_matrices(rot[old], rot_now[fading], w[:, None])
            off_now[fading] = off[old] * (1 - w[:, None]) + off_now[fading] * w[:, None]
        return BodyPose(rotations=rot_now, offset=off_now), [self.actions[a] for a in cur]

    def _amass_pose(self, p, i):
        clip = self._clips[self._clip_of[p]]
        k = int((self._clip_start[p] + i) % clip.num_frames)
        rot = clip.rotations[k].copy()
        # The planned heading replaces the clip's own yaw (it was integrated from it).
        rot[0] = rotation_z(-self._clip_yaw[self._clip_of[p]][k]) @ rot[0]
        z = float(self._clip_pelvis_z(p, k)) + self._clip_z0[p]
        return rot, z, f"amass:{clip.name}"

    def frame(self, i: int) -> SceneFrame:
        i = int(i)
        if not 0 <= i < self.cfg.num_frames:
            raise ValueError(f"frame index: {i} is outside [0, {self.cfg.num_frames}) "
                             f"(SceneConfig.num_frames)")
        N = self.cfg.num_people
        plan = self.plan
        if self._clips:
            rotations = np.zeros((N, 22, 3, 3))
            pelvis = np.zeros((N, 3))
            actions = []
            for p in range(N):
                rot, z, a = self._amass_pose(p, i)
                rot[0] = rotation_z(plan.heading[p, i]) @ rot[0]
                rotations[p], pelvis[p] = rot, (*plan.xy[p, i], z)
                actions.append(a)
        else:
            pose, actions = self._library_poses(i)
            rotations, pelvis = place_pose(pose, plan.xy[:, i], plan.heading[:, i])
        glob = global_rotations(rotations)
        bodies = self.avatars.pose(glob, pelvis)
        return SceneFrame(index=i, time=i / self.cfg.fps, person_ids=self.person_ids,
                          vertices=bodies.vertices, faces=self.avatars.faces,
                          vertex_part=self.avatars.vertex_part, joints15=bodies.joints15,
                          coco17=bodies.coco17, colors=self.colors, actions=actions,
                          props=self.props)

