"""Embedded procedural motion library: walk, run, turn, idle, jump, squat, wave, reach, dribble,
shoot, defend, in the SMPL 22-joint representation (sim.motion.joints), no download.

Physically grounded where it matters for sensors and labels:
- Legs are solved by two-link inverse kinematics on the avatar's own thigh / shin lengths, so the
  ankle goes exactly where the gait puts it. In stance a foot moves backwards relative to the
  pelvis at the walking speed, i.e. it stays still on the ground (no foot skating); the stride
  length follows a Froude-number law of the leg length, and the cycle rate is speed / stride.
- The pelvis height is the highest the stance legs allow (inverted-pendulum bob while walking,
  flight phases when running, ballistic arcs for jumps).
Poses are produced per frame from (action, time in action, gait phase, speed), so a scene planner
can drive many people along its own paths: `body_pose` returns local rotations whose root entry is
only the body tilt (canonical frame) plus the pelvis offset in the person's heading frame;
`place_pose` puts that on a world path point and heading. `library_clip` renders a whole
MotionClip on a straight path for a single person.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from sim.motion.clip import LIBRARY_ACTIONS, MotionClip
from sim.motion.joints import NUM_JOINTS, SJ
from sim.motion.retarget import UPRIGHT_FACING_X
from sim.geometry import from_box_frame, rotation_x, rotation_y, rotation_z

G = 9.81


@dataclass
class BodyDims:
    """Leg geometry of one avatar (metres), from its T-posed pivots."""
    thigh: float
    shin: float
    ankle_height: float      # ankle pivot above the sole, standing
    hip_drop: float          # pelvis pivot above the hip pivots
    hip_half_width: float
    pelvis_height: float     # standing pelvis pivot height
    hip_forward: float = 0.0  # hip pivots ahead of the pelvis pivot (negative: behind)

    @property
    def leg(self) -> float:
        return self.thigh + self.shin

    @classmethod
    def from_avatars(cls, avatars, index: int) -> "BodyDims":
        rot = np.broadcast_to(UPRIGHT_FACING_X, (1, NUM_JOINTS, 3, 3))
        H = float(avatars.pelvis_height[index])
        piv = avatars.pivots(rot, np.array([[0.0, 0.0, H]]), np.array([index]))[0]
        hip, knee, ankle = piv[SJ["l_hip"]], piv[SJ["l_knee"]], piv[SJ["l_ankle"]]
        return cls(thigh=float(np.linalg.norm(knee - hip)),
                   shin=float(np.linalg.norm(ankle - knee)),
                   ankle_height=float(ankle[2]), hip_drop=float(H - hip[2]),
                   hip_half_width=float(abs(hip[1] - piv[0, 1])), pelvis_height=H,
                   hip_forward=float(hip[0] - piv[0, 0]))


@dataclass
class Style:
    """Per-person variation of the same action."""
    arm_swing: float = 1.0
    lean: float = 0.0           # extra forward lean (rad)
    step_width: float = 0.02    # extra lateral foot offset (m)
    cadence: float = 1.0        # stride-length multiplier^-1 (1 = the Froude law)
    right_handed: bool = True
    time_offset: float = 0.0    # phase offset of cyclic stationary actions (s)

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "Style":
        return cls(arm_swing=rng.uniform(0.7, 1.3), lean=rng.uniform(-0.03, 0.06),
                   step_width=rng.uniform(0.0, 0.05), cadence=rng.uniform(0.93, 1.08),
                   right_handed=bool(rng.uniform() < 0.85), time_offset=rng.uniform(0, 10))


def stack_bodies(bodies) -> BodyDims:
    """Several people's BodyDims as one whose fields are (n,) arrays: body_pose then poses one
    person per row (times, phases and speeds given per row)."""
    return BodyDims(**{f.name: np.array([getattr(b, f.name) for b in bodies], dtype=np.float64)
                       for f in fields(BodyDims)})


def stack_styles(styles) -> Style:
    """Several people's Styles as one with (n,) array fields (see stack_bodies)."""
    return Style(**{f.name: np.array([getattr(st, f.name) for st in styles])
                    for f in fields(Style)})


def take_rows(stacked, rows):
    """The people `rows` of a stacked BodyDims / Style."""
    return type(stacked)(**{f.name: getattr(stacked, f.name)[rows] for f in fields(stacked)})


@dataclass
class BodyPose:
    rotations: np.ndarray   # (T, 22, 3, 3): [:, 0] = body tilt in the canonical frame
    offset: np.ndarray      # (T, 3): pelvis (forward, left) offset from the path point, z height


def stride_length(speed, body: BodyDims, style: Style | None = None) -> np.ndarray:
    """Distance of one gait cycle (two steps) at `speed` (Froude law, walk and run)."""
    v = np.maximum(np.asarray(speed, dtype=np.float64), 0.0)
    froude = v / np.sqrt(G * body.leg)
    k = np.interp(v, [1.8, 2.4], [1.15, 1.40])   # runners take relatively longer steps
    scale = 1.0 if style is None else 1.0 / style.cadence
    return 2.0 * body.leg * k * np.sqrt(froude) * scale


def phase_rate(action: str, speed, body: BodyDims, style: Style | None = None,
               gait_speed=None) -> np.ndarray:
    """Gait cycles per second for `action`: the planner integrates it into a phase.

    `speed` is the path speed actually covered; `gait_speed` (default: the same) the smoothed
    speed that sets the stride geometry. The phase advances by distance / stride, and people
    whose path is blocked keep stepping in place (~1.6 steps/s) instead of freezing mid-step."""
    v = np.asarray(speed, dtype=np.float64)
    if action == "turn":
        return np.full_like(v, 0.8)          # stepping in place, ~1.6 steps/s
    if action in ("walk", "run", "dribble"):
        vg = v if gait_speed is None else np.asarray(gait_speed, dtype=np.float64)
        S = stride_length(np.maximum(vg, 0.5 * v), body, style)
        rate = np.where(S > 1e-6, v / np.maximum(S, 1e-6), 0.0)
        return np.maximum(rate, 0.8 * np.clip(1 - vg / 0.6, 0, 1))
    return np.zeros_like(v)


def _legs(body: BodyDims, pelvis_z, feet, tilt, foot_pitch):
    """Two-link IK. feet: (T, 2, 3) ankle targets as (forward, left, up) relative to the pelvis
    ground point (leg 0 = left); tilt (T, 3, 3) body tilt (canonical); foot_pitch (T, 2) rad,
    positive = toes down. Returns hip, knee, ankle local rotations, each (T, 2, 3, 3)."""
    T = len(pelvis_z)
    side = np.array([1.0, -1.0])
    ones = np.ones(2)
    hip_c = np.stack(np.broadcast_arrays(side * _col(body.hip_half_width),
                                         -_col(body.hip_drop) * ones,
                                         _col(body.hip_forward) * ones), -1)
    hip_world = np.einsum("tij,tkj->tki", tilt, np.broadcast_to(hip_c, (T, 2, 3)))
    hip_world[..., 1] += pelvis_z[:, None]
    ankle_c = np.stack([feet[..., 1], feet[..., 2], feet[..., 0]], -1)    # canonical axes
    t = np.einsum("tji,tkj->tki", tilt, ankle_c - hip_world)               # tilt^T (ankle - hip)
    l1, l2 = _col(body.thigh), _col(body.shin)
    r = np.clip(np.linalg.norm(t, axis=-1), 0.35 * (l1 + l2), 0.999 * (l1 + l2))
    phi = np.arctan2(t[..., 0], -t[..., 1])
    alpha = np.arctan2(t[..., 2], np.hypot(t[..., 0], t[..., 1]))
    delta = np.arccos(np.clip((l1 ** 2 + r ** 2 - l2 ** 2) / (2 * l1 * r), -1, 1))
    kappa = np.pi - np.arccos(np.clip((l1 ** 2 + l2 ** 2 - r ** 2) / (2 * l1 * l2), -1, 1))
    hip = rotation_z(phi) @ rotation_x(-(alpha + delta))
    knee = rotation_x(kappa)
    chain = tilt[:, None] @ hip @ knee
    ankle = np.swapaxes(chain, -1, -2) @ rotation_x(foot_pitch)
    return hip, knee, ankle


def _arm(side: float, down, swing, elbow, twist=0.0):
    """Shoulder and elbow rotations: arm lowered by `down` from the T-pose (rad, 0 = horizontal,
    pi/2 = hanging), swung forward by `swing`, elbow flexed by `elbow` (forearm forward)."""
    shoulder = rotation_x(-np.asarray(swing)) @ rotation_y(side * np.asarray(twist)) @ \
        rotation_z(-side * np.asarray(down))
    return shoulder, rotation_y(-side * np.asarray(elbow))


def _frontal_arm(side: float, raise_angle, forearm_up):
    """Arm raised sideways (`raise_angle` above horizontal) with the forearm rotated up in the
    frontal plane by `forearm_up` (waving)."""
    return rotation_z(side * np.asarray(raise_angle)), rotation_z(side * np.asarray(forearm_up))


class _Pose:
    """Mutable per-frame joint rotations with identity defaults."""

    def __init__(self, T):
        self.R = np.broadcast_to(np.eye(3), (T, NUM_JOINTS, 3, 3)).copy()
        self.offset = np.zeros((T, 3))

    def set(self, name, R):
        self.R[:, SJ[name]] = R

    def arms(self, left, right):
        for name, (s, e) in (("l", left), ("r", right)):
            self.set(f"{name}_shoulder", s)
            self.set(f"{name}_elbow", e)

    def legs(self, hip, knee, ankle):
        for k, name in enumerate(("l", "r")):
            self.set(f"{name}_hip", hip[:, k])
            self.set(f"{name}_knee", knee[:, k])
            self.set(f"{name}_ankle", ankle[:, k])

    def trunk(self, lean, twist=0.0, side=0.0, head_comp=0.6):
        """Spread a forward lean / twist / side bend over the three spine joints; the neck
        compensates part of the lean so the gaze stays level."""
        lean, twist, side = (np.asarray(a, dtype=np.float64) for a in (lean, twist, side))
        seg = rotation_x(lean / 3) @ rotation_y(twist / 3) @ rotation_z(side / 3)
        for name in ("spine1", "spine2", "spine3"):
            self.set(name, seg)
        self.set("neck", rotation_x(-head_comp * lean) @ rotation_y(-0.5 * twist))

    def result(self, tilt):
        self.R[:, 0] = tilt
        return BodyPose(rotations=self.R, offset=self.offset)


def _col(x):
    """Scalar -> (1,), per-row array (T,) -> (T, 1): broadcasts against (T, 2) leg arrays."""
    return np.asarray(x, dtype=np.float64)[..., None]


def _standing_feet(body, style, T, extra_width=0.0, forward=0.0):
    feet = np.zeros((T, 2, 3))
    feet[..., 0] = np.reshape(forward, (-1, 1)) if np.ndim(forward) else forward
    feet[..., 1] = np.array([1.0, -1.0]) * _col(body.hip_half_width + style.step_width
                                                 + extra_width)
    feet[..., 2] = _col(body.ankle_height)
    return feet


def _stand(body, style, T, drop, tilt, feet=None, pitch=None):
    """Legs for a standing pose with the pelvis lowered by `drop` (feet flat)."""
    feet = _standing_feet(body, style, T) if feet is None else feet
    lateral = np.abs(feet[..., 1]) - _col(body.hip_half_width)
    reach = (_col(body.hip_drop) + feet[..., 2] + np.sqrt(np.maximum(
        _col(0.995 * body.leg) ** 2 - lateral ** 2 - feet[..., 0] ** 2, 0))).min(axis=1)
    z = np.minimum(body.pelvis_height - drop, reach)
    pitch = np.zeros((T, 2)) if pitch is None else pitch
    return z, _legs(body, z, feet, tilt, pitch)


def stance_touchdown(speed, body: BodyDims, style: Style, action: str):
    """Gait geometry at touchdown: (stance fraction, forward foot offset from the pelvis ground
    point, lateral foot offset) at `speed`. A scene that knows when and where a foot touched
    down can keep it planted through turns and speed changes (see `body_pose(plant=...)`)."""
    v = np.maximum(np.asarray(speed, dtype=np.float64), 0.0)
    beta = np.interp(v, [1.8, 2.4], [0.62, 0.38])
    S = np.zeros_like(v) if action == "turn" else stride_length(v, body, style)
    return beta, beta * S / 2, body.hip_half_width + style.step_width


def _gait(t, phase, speed, body, style, action, plant=None):
    T = len(t)
    v = np.maximum(speed, 0.0)
    S = stride_length(v, body, style)
    if action == "turn":
        S = np.zeros(T)
    beta = np.interp(v, [1.8, 2.4], [0.62, 0.38])          # stance fraction, walk -> run
    run = np.interp(v, [1.8, 2.6], [0.0, 1.0])
    moving = 1.0   # gait actions always step (in place when the path is blocked)
    lift_h = moving * body.leg * (0.07 + 0.12 * run)
    feet = _standing_feet(body, style, T)
    pitch = np.zeros((T, 2))
    unorm = np.zeros((T, 2))
    comp = np.zeros(T)
    knee_factor = 0.93 if action == "dribble" else 0.97
    reach = np.zeros((T, 2))
    for k, offset in enumerate((0.0, 0.5)):
        psi = np.mod(phase + offset, 1.0)
        stance = psi < beta
        half = beta * S / 2
        s_sw = np.clip((psi - beta) / np.maximum(1 - beta, 1e-6), 0, 1)
        u = np.where(stance, half * (1 - 2 * psi / np.maximum(beta, 1e-6)),
                     -half + 2 * half * (1 - np.cos(np.pi * s_sw)) / 2)
        lift = np.where(stance, 0.0, lift_h * np.sin(np.pi * s_sw))
        feet[:, k, 0] = u
        if plant is not None:
            # World-fixed contacts given by the caller (body-frame forward, left): in stance the
            # foot stays there; in swing it leaves from there and blends into the gait's own
            # path, reaching the gait's touchdown point (where the next contact is placed).
            known = np.isfinite(plant[:, k, 0])
            w_sw = np.where(stance, 0.0, (1 - np.cos(np.pi * s_sw)) / 2)
            du = np.where(known, plant[:, k, 0] - np.where(stance, u, -half), 0.0)
            dl = np.where(known, plant[:, k, 1] - feet[:, k, 1], 0.0)
            feet[:, k, 0] = u + (1 - w_sw) * du
            feet[:, k, 1] = feet[:, k, 1] + (1 - w_sw) * dl
        feet[:, k, 2] = body.ankle_height + lift
        pitch[:, k] = np.where(stance, 0.0, -0.35 * np.sin(np.pi * s_sw) * moving)
        unorm[:, k] = np.where(half > 1e-6, u / np.maximum(half, 1e-6), 0.0)
        Lk = knee_factor * body.leg
        lateral = np.abs(feet[:, k, 1]) - body.hip_half_width
        reach[:, k] = body.hip_drop + body.ankle_height + lift + np.sqrt(
            np.maximum(Lk ** 2 - feet[:, k, 0] ** 2 - lateral ** 2, 0))
        # Running: the stance leg compresses like a spring (pelvis lowest mid-stance).
        squash = np.sin(np.pi * psi / np.maximum(beta, 1e-6))
        comp += np.where(stance, run * 0.05 * body.leg * squash, 0)
    z = np.minimum(body.pelvis_height - 0.005, reach.min(axis=1)) - comp
    lean = {"walk": 0.04, "turn": 0.0, "run": 0.04, "dribble": 0.30}[action]
    lean = lean + 0.12 * run + style.lean
    tilt = rotation_x(lean * np.ones(T) * 0.5)
    hip, knee, ankle = _legs(body, z, feet, tilt, pitch)
    P = _Pose(T)
    P.legs(hip, knee, ankle)
    P.offset[:, 2] = z
    amp = style.arm_swing * (0.30 * np.clip(v / 1.3, 0, 1.3) + 0.35 * run)
    elbow_base = 0.25 + 1.15 * run
    # Each arm swings with the opposite leg.
    hang = 1.35 - 0.1 * run
    left = _arm(1.0, hang, amp * unorm[:, 1], elbow_base + 0.2 * np.maximum(unorm[:, 1], 0))
    right = _arm(-1.0, hang, amp * unorm[:, 0], elbow_base + 0.2 * np.maximum(unorm[:, 0], 0))
    if action == "dribble":
        bounce = 0.5 + 0.5 * np.sin(4 * np.pi * phase)     # one bounce per step
        ball_r = _arm(-1.0, 1.15, 0.55 + 0.15 * bounce, 0.35 + 0.6 * bounce)
        ball_l = _arm(1.0, 1.15, 0.55 + 0.15 * bounce, 0.35 + 0.6 * bounce)
        rh = np.broadcast_to(np.asarray(style.right_handed, dtype=bool), (T,))[:, None, None]
        right = tuple(np.where(rh, b, r) for b, r in zip(ball_r, right))
        left = tuple(np.where(rh, lt, b) for b, lt in zip(ball_l, left))
    P.arms(left, right)
    P.trunk(lean * 0.5, twist=-0.12 * amp * unorm[:, 0])
    return P.result(tilt)


def _cycle(t, period):
    return np.mod(t, period) / period


def _idle(t, body, style):
    T = len(t)
    tt = t + style.time_offset
    sway = 0.025 * np.sin(2 * np.pi * tt / 4.0)
    tilt = rotation_x(np.full(T, 0.02)) @ rotation_z(0.03 * np.sin(2 * np.pi * tt / 4.0))
    feet = _standing_feet(body, style, T)
    feet[..., 1] -= sway[:, None]
    z, legs = _stand(body, style, T, 0.01, tilt, feet)
    P = _Pose(T)
    P.legs(*legs)
    P.offset[:, 1] = sway
    P.offset[:, 2] = z
    breathe = 0.03 * np.sin(2 * np.pi * tt / 3.5)
    P.arms(_arm(1.0, 1.38, 0.05 + breathe, 0.2), _arm(-1.0, 1.38, 0.05 - breathe, 0.2))
    P.trunk(0.02 + breathe)
    P.set("head", rotation_y(0.4 * np.sin(2 * np.pi * tt / 7.0)))
    return P.result(tilt)


def _squat(t, body, style):
    T = len(t)
    c = _cycle(t + style.time_offset, 3.0)
    depth = 0.5 * (1 - np.cos(2 * np.pi * c))
    drop = 0.38 * body.leg * depth
    lean = 0.55 * depth
    tilt = rotation_x(lean * 0.6)
    feet = _standing_feet(body, style, T, extra_width=0.06, forward=0.04 + 0.12 * depth)
    z, legs = _stand(body, style, T, drop, tilt, feet)
    P = _Pose(T)
    P.legs(*legs)
    P.offset[:, 0] = -0.12 * depth
    P.offset[:, 2] = z
    arms = 1.5 * depth
    P.arms(_arm(1.0, 1.38, arms, 0.2), _arm(-1.0, 1.38, arms, 0.2))
    P.trunk(lean * 0.4)
    return P.result(tilt)


def _jump(t, body, style, height=0.25, period=2.2, arm_mode="jump"):
    T = len(t)
    c = np.mod(t, period)
    flight = np.sqrt(8 * height / G)
    t0, t1 = 0.55, 0.55 + 0.18                         # crouch until t0, push until t1
    t2 = t1 + flight                                   # landing
    crouch = np.interp(c, [0, t0, t1, t2, t2 + 0.15, t2 + 0.5], [0, 1, 0, 0, 0.6, 0])
    lift = np.where((c >= t1) & (c < t2),
                    4 * height * ((c - t1) / flight) * (1 - (c - t1) / flight), 0.0)
    air = ((c >= t1) & (c < t2)).astype(float)
    drop = 0.22 * body.leg * crouch
    lean = 0.35 * crouch
    tilt = rotation_x(lean * 0.6)
    feet = _standing_feet(body, style, T)
    tuck = air * np.sin(np.pi * np.clip((c - t1) / flight, 0, 1))   # legs tuck, toes point
    feet[..., 2] += (lift - 0.04 * tuck)[:, None]
    pitch = np.repeat((0.35 * tuck)[:, None], 2, 1)
    z, legs = _stand(body, style, T, drop - lift, tilt, feet, pitch)
    P = _Pose(T)
    P.legs(*legs)
    P.offset[:, 2] = z
    if arm_mode == "jump":
        swing = np.interp(c, [0, t0, t1, t2, t2 + 0.5], [0.0, -0.7, 2.6, 2.4, 0.0])
        P.arms(_arm(1.0, 1.3, swing, 0.3), _arm(-1.0, 1.3, swing, 0.3))
    else:  # shot: ball to the chest, then both arms up with the elbows extending at release
        swing = np.interp(c, [0, t0, t1, t1 + flight / 2, t2 + 0.6], [0.3, 1.2, 2.2, 2.7, 0.3])
        elbow = np.interp(c, [0, t0, t1, t1 + flight / 2, t2 + 0.6], [0.3, 1.8, 1.5, 0.2, 0.3])
        P.arms(_arm(1.0, 1.2, swing, elbow, twist=0.3), _arm(-1.0, 1.2, swing, elbow, twist=0.3))
    P.trunk(lean * 0.4)
    return P.result(tilt)


def _wave(t, body, style):
    P0 = _idle(t, body, style)
    wave = 1.35 + 0.4 * np.sin(2 * np.pi * 2.0 * (t + style.time_offset))
    for side, name in ((-1.0, "r"), (1.0, "l")):
        s, e = _frontal_arm(side, np.full(len(t), 0.25), wave)
        _set_hand_arm(P0, style, name, s, e)
    return P0


def _set_hand_arm(pose, style, name, shoulder, elbow):
    """Use the arm rotations on the rows whose preferred hand is `name` ('r' or 'l')."""
    rh = np.broadcast_to(np.asarray(style.right_handed, dtype=bool), (len(shoulder),))
    rows = rh if name == "r" else ~rh
    pose.rotations[rows, SJ[f"{name}_shoulder"]] = shoulder[rows]
    pose.rotations[rows, SJ[f"{name}_elbow"]] = elbow[rows]


def _reach(t, body, style):
    P0 = _idle(t, body, style)
    c = _cycle(t + style.time_offset, 2.5)
    amount = 0.5 * (1 - np.cos(2 * np.pi * c))
    for side, name in ((-1.0, "r"), (1.0, "l")):
        s, e = _arm(side, 1.38 - 0.3 * amount, 0.1 + 2.1 * amount, 0.3 * (1 - amount))
        _set_hand_arm(P0, style, name, s, e)
    return P0


def _defend(t, body, style):
    T = len(t)
    tt = t + style.time_offset
    sway = 0.07 * np.sin(2 * np.pi * 0.7 * tt)
    bounce = 0.015 * np.sin(2 * np.pi * 2.8 * tt)
    lean = 0.35
    tilt = rotation_x(np.full(T, lean * 0.6))
    feet = _standing_feet(body, style, T, extra_width=0.18)
    feet[..., 1] -= sway[:, None]
    z, legs = _stand(body, style, T, 0.13 * body.leg + bounce, tilt, feet)
    P = _Pose(T)
    P.legs(*legs)
    P.offset[:, 1] = sway
    P.offset[:, 2] = z
    P.arms(_arm(1.0, 0.55, 0.35, 0.5), _arm(-1.0, 0.55, 0.35, 0.5))
    P.trunk(np.full(T, lean * 0.4))
    return P.result(tilt)


def body_pose(action: str, t, phase, speed, body: BodyDims, style: Style,
              plant=None) -> BodyPose:
    """The body of one person for frames with times-in-action `t` (T,), gait `phase` (T,) in
    cycles and path `speed` (T,) m/s. For gait actions, `plant` (T, 2, 2) optionally gives each
    foot's current contact point (forward, left) relative to the pelvis ground point: where it
    touched down for its current or last stance (NaN: use the gait's own). Feet then stay where
    they touched down while the path turns or changes speed, and swing from there."""
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    phase = np.broadcast_to(np.asarray(phase, dtype=np.float64), t.shape)
    speed = np.broadcast_to(np.asarray(speed, dtype=np.float64), t.shape)
    if action in ("walk", "run", "dribble", "turn"):
        return _gait(t, phase, speed, body, style, action, plant)
    if action == "idle":
        return _idle(t, body, style)
    if action == "squat":
        return _squat(t, body, style)
    if action == "jump":
        return _jump(t, body, style)
    if action == "shoot":
        return _jump(t, body, style, height=0.18, period=2.6, arm_mode="shoot")
    if action == "wave":
        return _wave(t, body, style)
    if action == "reach":
        return _reach(t, body, style)
    if action == "defend":
        return _defend(t, body, style)
    raise ValueError(f"action: unknown {action!r}; known: {LIBRARY_ACTIONS}")


def place_pose(pose: BodyPose, path_xy, heading):
    """World root rotation and pelvis for a BodyPose on path points (T, 2) with headings (T,).
    Returns (rotations (T, 22, 3, 3) with the world root, pelvis (T, 3))."""
    heading = np.asarray(heading, dtype=np.float64)
    Rz = rotation_z(heading)
    rotations = pose.rotations.copy()
    rotations[:, 0] = Rz @ UPRIGHT_FACING_X @ pose.rotations[:, 0]
    pelvis = from_box_frame(pose.offset, heading, path_xy)   # body-frame offset, on the path
    return rotations, pelvis


def library_clip(action: str, duration: float, fps: float, body: BodyDims, style: Style,
                 speed: float = 0.0, heading: float = 0.0) -> MotionClip:
    """One person doing `action` for `duration` s on a straight path from the origin, as a
    MotionClip for this body (source_pelvis_height = its own, so retargeting keeps metres)."""
    if duration <= 0 or fps <= 0:
        raise ValueError(f"library_clip: duration and fps must be > 0, got {duration}, {fps}")
    T = int(round(duration * fps)) + 1
    t = np.arange(T) / fps
    moving = action in ("walk", "run", "dribble")
    v = np.full(T, speed if moving else 0.0)
    phase = np.cumsum(np.r_[0.0, phase_rate(action, v[:-1], body, style) / fps])
    d = v * t
    path = np.stack([np.cos(heading) * d, np.sin(heading) * d], -1)
    pose = body_pose(action, t, phase, v, body, style)
    rotations, pelvis = place_pose(pose, path, np.full(T, heading))
    return MotionClip(rotations=rotations, trans=pelvis, fps=fps, name=f"library:{action}",
                      source_pelvis_height=body.pelvis_height)
