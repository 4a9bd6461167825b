"""Structured configuration: schemas (dataclasses) for every config group and one up-front validator.

Hydra composes `conf/` into a plain mapping; `load_config` turns it into typed dataclasses and checks
every key and value before any work starts. Any problem stops with one line, `ConfigError:
<dotted.key>: <reason>`, instead of a traceback from deep inside a run. Each module that owns
settings (avatars, motion, scene, lidar, render) defines its own dataclass; this module composes them.
"""
from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

import numpy as np


from sim.errors import UserError


class ConfigError(UserError):
    """A configuration problem, reported as one line naming the key."""


# ---------------------------------------------------------------------------------------------
# Generic builder: mapping -> dataclass, with unknown-key and type checks and per-class validate()
# ---------------------------------------------------------------------------------------------
def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value, tp, path: str):
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any or tp is object:
        return value
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, path)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{path}: invalid value {value!r}")
    if typing.get_origin(tp) is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: must be one of {list(args)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        return build_dataclass(tp, value, path)
    if origin in (list, tuple) or tp in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        elem = args[0] if args else Any
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        out = [_coerce(v, elem, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if (origin is tuple or tp is tuple) else out
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"{path}: expected true/false, got {value!r}")
        return bool(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        value = float(value)
        if not np.isfinite(value):
            raise ConfigError(f"{path}: must be finite, got {value}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    return value


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def build_dataclass(cls, data, path: str = ""):
    """Build dataclass `cls` from a mapping, naming the dotted key of any problem."""
    if isinstance(data, cls):
        return data
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'}: expected a mapping for {cls.__name__}, got {data!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in known:
            raise ConfigError(f"{_join(path, key)}: unknown key (valid keys: {', '.join(sorted(known))})")
    kwargs = {k: _coerce(v, hints.get(k, Any), _join(path, k)) for k, v in data.items()}
    try:
        obj = cls(**kwargs)
        validate = getattr(obj, "validate", None)
        if callable(validate):
            validate()
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        first = msg.split()[0] if msg.split() else ""
        leaf = path.rsplit(".", 1)[-1]
        if first.startswith(leaf + ".") or first == leaf + ":":  # message already names this section
            parent = path.rsplit(".", 1)[0] if "." in path else ""
            raise ConfigError(f"{parent}.{msg}" if parent else msg) from None
        if not path:
            raise ConfigError(msg) from None
        raise ConfigError(f"{path}.{msg}" if first.endswith(":") else f"{path}: {msg}") from None
    return obj


def to_plain(obj):
    """Dataclasses (nested) -> plain dicts/lists, for params.yaml and dataset metadata."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


# ---------------------------------------------------------------------------------------------
# Schemas owned by this module: rig, labels, output, top level
# ---------------------------------------------------------------------------------------------
@dataclass
class NodeConfig:
    """One sensor node: a camera and a LiDAR on the same pole, both aimed at `target`."""
    name: str
    position: list[float]
    target: list[float]
    lidar_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.15])  # LiDAR above the camera

    def validate(self):
        for key in ("position", "target", "lidar_offset"):
            if len(getattr(self, key)) != 3:
                raise ValueError(f"{key}: expected [x, y, z]")
        if self.position[2] <= 0.0:
            raise ValueError(f"position: z={self.position[2]} puts the sensors at or below the ground")
        if self.position[2] + self.lidar_offset[2] <= 0.0:
            raise ValueError("lidar_offset: puts the LiDAR at or below the ground")
        if np.linalg.norm(np.subtract(self.target, self.position)) < 0.1:
            raise ValueError("target: coincides with position")


@dataclass
class CameraConfig:
    width: int = 2048
    height: int = 1536
    fx: float = 1207.0
    fy: float = 1207.0
    cx: float | None = None  # default: image centre
    cy: float | None = None
    dist: list[float] = field(default_factory=lambda: [0.0] * 5)

    def validate(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError("width: image size must be positive")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError("fx: focal length must be positive")
        if len(self.dist) != 5:
            raise ValueError("dist: expected 5 coefficients (k1, k2, p1, p2, k3)")


@dataclass
class RigConfig:
    name: str
    bounds: list[float]
    num_people: int
    nodes: list[NodeConfig]
    camera: CameraConfig = field(default_factory=CameraConfig)
    props: list[str] = field(default_factory=list)

    def validate(self):
        if len(self.bounds) != 4 or not (self.bounds[0] < self.bounds[1] and self.bounds[2] < self.bounds[3]):
            raise ValueError("bounds: expected [xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax")
        if self.num_people <= 0:
            raise ValueError(f"num_people: must be at least 1, got {self.num_people}")
        if not self.nodes:
            raise ValueError("nodes: a rig needs at least one sensor node")
        names = [n.name for n in self.nodes]
        if len(set(names)) != len(names):
            raise ValueError(f"nodes: duplicate node names {names}")


@dataclass
class LabelConfig:
    det2d_sigma_px: float = 4.0
    det2d_outlier_prob: float = 0.02
    det2d_swap_prob: float = 0.03
    det2d_miss_occluded_prob: float = 0.5
    det2d_miss_prob: float = 0.01
    occlusion_tolerance_m: float = 0.05
    box_margin_m: float = 0.0

    def validate(self):
        if self.det2d_sigma_px < 0:
            raise ValueError("det2d_sigma_px: must be >= 0")
        for key in ("det2d_outlier_prob", "det2d_swap_prob", "det2d_miss_occluded_prob", "det2d_miss_prob"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"{key}: a probability must be in [0, 1]")
        if self.occlusion_tolerance_m < 0 or self.box_margin_m < 0:
            raise ValueError("occlusion_tolerance_m: must be >= 0")


@dataclass
class OutputConfig:
    shard_frames: int = 10
    workers: int = 1
    progress: bool = True

    def validate(self):
        if self.shard_frames <= 0:
            raise ValueError("shard_frames: must be at least 1")
        if self.workers <= 0:
            raise ValueError("workers: must be at least 1")


@dataclass
class SplitConfig:
    """One split the DVC `simulate` stage writes (sim/stage.py)."""
    seed: int
    frames: int
    images: bool = True    # false: no camera images for this split, whatever `render` says


def _section_schemas() -> dict[str, type]:
    """Schemas of the sections owned by other modules (imported lazily: heavy dependencies)."""
    from sim.avatars import AvatarConfig
    from sim.lidar import LidarConfig
    from sim.motion import MotionConfig
    from sim.render import RenderConfig

    return {"avatars": AvatarConfig, "motion": MotionConfig, "lidar": LidarConfig, "render": RenderConfig}


@dataclass
class SimConfig:
    rig: RigConfig
    lidar: Any
    avatars: Any
    motion: Any
    render: Any
    labels: LabelConfig = field(default_factory=LabelConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    seed: int = 0
    frames: int = 20
    fps: float = 10.0
    out: str = "data/sim/default"
    raycaster: str = "open3d"
    raycast_faces: int = 4000
    lidar_sampling: str = "raycast"
    splits: dict = field(default_factory=dict)

    def validate(self):
        if self.frames <= 0:
            raise ValueError(f"frames: must be at least 1, got {self.frames}")
        if self.fps <= 0:
            raise ValueError(f"fps: must be positive, got {self.fps}")
        if self.lidar_sampling not in ("raycast", "depth_image"):
            raise ValueError(f"lidar_sampling: must be 'raycast' or 'depth_image', got {self.lidar_sampling!r}")
        if self.raycast_faces < 0:
            raise ValueError("raycast_faces: must be >= 0 (0 = cast against the full body mesh)")
        from sim.raycast import RAYCASTERS

        if self.raycaster not in RAYCASTERS:
            raise ValueError(f"raycaster: unknown backend {self.raycaster!r} (choose from {sorted(RAYCASTERS)})")


# Sections of the composed config that belong to the pipeline, not the simulator.
PIPELINE_SECTIONS = ("detect", "pose")


def load_config(cfg) -> SimConfig:
    """Validate a composed config (DictConfig or mapping) into a SimConfig; raises ConfigError."""
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    data = {k: v for k, v in dict(cfg).items() if k not in PIPELINE_SECTIONS and k != "hydra"}
    for key in ("rig", "lidar", "avatars", "motion", "render"):
        if key not in data:
            raise ConfigError(f"{key}: missing config section")
    sections = _section_schemas()
    for key, schema in sections.items():
        data[key] = build_dataclass(schema, data[key], key)
    sim_cfg = build_dataclass(SimConfig, data, "")
    for name, split in sim_cfg.splits.items():
        build_dataclass(SplitConfig, split, f"splits.{name}")
    check_cameras_see_scene(sim_cfg.rig)
    return sim_cfg


def check_cameras_see_scene(rig: RigConfig) -> None:
    """Each camera must see some part of the scene volume (bounds x [0, 2] m height)."""
    from sim.rigs import build_cameras

    xmin, xmax, ymin, ymax = rig.bounds
    gx, gy, gz = np.meshgrid(np.linspace(xmin, xmax, 9), np.linspace(ymin, ymax, 9), [0.0, 1.0, 2.0])
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    for i, cam in enumerate(build_cameras(rig)):
        uv, depth = cam.project(pts, distort=False)
        if not np.any(cam.in_image(uv) & (depth > 0)):
            raise ConfigError(f"rig.nodes[{i}].target: camera {cam.name} does not see the scene bounds")
