"""The motion representation shared by every motion source, and the motion settings."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.motion.joints import NUM_JOINTS

LIBRARY_ACTIONS = ("walk", "run", "turn", "idle", "jump", "squat", "wave", "reach", "dribble",
                   "shoot", "defend")
# Actions whose root moves along the planned path (the others stay in place).
LOCOMOTION_ACTIONS = ("walk", "run", "dribble")


@dataclass
class MotionClip:
    """A motion in the SMPL 22-joint representation (see sim.motion.joints).

    rotations[:, 0] is the root (pelvis) orientation mapping SMPL canonical body axes to world
    axes (z up); rotations[:, 1:] are local joint rotations relative to the parent joint.
    trans is the world position of the pelvis in metres of the source skeleton, whose standing
    pelvis height is source_pelvis_height.
    """
    rotations: np.ndarray            # (T, 22, 3, 3) float64
    trans: np.ndarray                # (T, 3) float64
    fps: float
    name: str = ""
    source_pelvis_height: float = 0.93

    def __post_init__(self):
        self.rotations = np.asarray(self.rotations, dtype=np.float64)
        self.trans = np.asarray(self.trans, dtype=np.float64)
        T = len(self.rotations)
        if self.rotations.shape != (T, NUM_JOINTS, 3, 3):
            raise ValueError(f"MotionClip {self.name!r}: rotations must be (T, 22, 3, 3), "
                             f"got {self.rotations.shape}")
        if self.trans.shape != (T, 3):
            raise ValueError(f"MotionClip {self.name!r}: trans must be ({T}, 3), "
                             f"got {self.trans.shape}")
        if not self.fps > 0:
            raise ValueError(f"MotionClip {self.name!r}: fps must be > 0, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return len(self.rotations)

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps


def _default_weights() -> dict:
    # Basketball-flavoured default mix: mostly moving, some ball and arm actions.
    return {"walk": 3.0, "run": 2.0, "dribble": 2.0, "idle": 1.0, "turn": 0.5, "jump": 0.5,
            "shoot": 0.7, "defend": 1.0, "wave": 0.3, "reach": 0.3, "squat": 0.2}


@dataclass
class MotionConfig:
    """Where motion comes from and how it varies between people."""
    source: str = "library"                  # "library" | "amass"
    amass_files: list[str] = field(default_factory=list)
    action_weights: dict[str, float] = field(default_factory=_default_weights)
    walk_speed: tuple[float, float] = (0.9, 1.6)     # m/s
    run_speed: tuple[float, float] = (2.5, 4.0)
    dribble_speed: tuple[float, float] = (1.0, 2.5)
    action_duration: tuple[float, float] = (3.0, 8.0)  # seconds per action segment
    blend_time: float = 0.5                  # seconds to cross-fade between actions
    amass_pelvis_height: float = 0.93        # standing pelvis height of the AMASS source bodies

    def __post_init__(self):
        self.validate()

    def validate(self):
        if self.source not in ("library", "amass"):
            raise ValueError(f"source: must be 'library' or 'amass', got {self.source!r}")
        if self.source == "amass" and not self.amass_files:
            raise ValueError("amass_files: source 'amass' needs at least one npz file")
        unknown = set(self.action_weights) - set(LIBRARY_ACTIONS)
        if unknown:
            raise ValueError(f"action_weights: unknown actions {sorted(unknown)}; "
                             f"known: {LIBRARY_ACTIONS}")
        if any(w < 0 for w in self.action_weights.values()) or \
                sum(self.action_weights.values()) <= 0:
            raise ValueError("action_weights: need non-negative weights with a positive sum")
        for key in ("walk_speed", "run_speed", "dribble_speed", "action_duration"):
            lo, hi = getattr(self, key)
            if not 0 < lo <= hi:
                raise ValueError(f"{key}: need 0 < low <= high, got ({lo}, {hi})")
        if self.blend_time < 0:
            raise ValueError("blend_time: must be >= 0")
        if not self.amass_pelvis_height > 0:
            raise ValueError("amass_pelvis_height: must be > 0")
