"""LiDAR simulation: scan patterns, a noise model, and the scan itself (rays from the sensor origin).

Sensor frame (Livox convention): x forward (boresight), y left, z up. A `Lidar` has a 4x4
sensor->world pose; its pattern yields unit ray directions in the sensor frame plus each ray's
time offset inside the frame; `Lidar.scan` casts them from the sensor's own origin through a
`sim.raycast.Raycaster` and turns first hits into noisy returns. Equations and figures:
docs/sensors.md.

Patterns
- Livox Mid-40 rosette (the LiCamPose paper's equation): point n of a frame has polar angle
  theta = theta0 + 0.0017 n and off-boresight angle r = alpha cos(3.825 theta), alpha = FOV/2
  (19.2 deg), n in [0, t * rate) for integration time t (rate 100,000 points/s). theta0 is the
  random start angle of the frame.
- Mid-100: three Mid-40 units yawed -30, 0, +30 deg about z (98.4 x 38.4 deg, 300,000 points/s).
- Multi-line spinning (Velodyne-like): `channels` rings over a vertical FOV, one sweep of the
  horizontal FOV per frame at a fixed horizontal resolution.
- Uniform random directions over an azimuth x elevation window (uniform in solid angle).

Models: one config schema per model (`Mid40Config`, `Mid100Config`, `MultilineConfig`,
`RandomLidarConfig`), each with only its own keys, behind one interface (`LidarModelConfig`:
`make_pattern()`, `in_fov()`, `validate()`); `register_lidar_model` makes a new schema selectable as
`model: <name>` in the `lidar` group and in a rig node's `lidar` (sim/rigs builds every LiDAR
through that interface).

Speed: the rosette is periodic in theta (period 2 pi q for k = p/q, 80 pi for k = 3.825 = 153/40,
i.e. 1.48 s of points), so a table of one period (+ one frame) of directions is computed once per
pattern and a frame is a slice of it starting at a random integer offset n0 (theta0 = 0.0017 n0).
That is the paper's equation with theta0 drawn on a 0.0017 rad lattice instead of continuously,
which changes nothing observable (theta0 is a uniformly random start anyway) and turns per-frame
ray generation into one 3x3 rotation per unit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache
from typing import ClassVar

import numpy as np

from sim.geometry import Camera, rotation_z
from sim.raycast import Raycaster, RayHits
from sim.rng import normal_f32, rng_for

MID40_FOV_DEG = 38.4
MID40_RATE_HZ = 100_000.0
ROSETTE_K = 3.825
ROSETTE_STEP_RAD = 0.0017
MID100_YAWS_DEG = (-30.0, 0.0, 30.0)


# --- configuration ----------------------------------------------------------------------------
@dataclass
class LidarNoiseConfig:
    """Return model: detection threshold on reflectivity * cos(incidence) / range^2, dropout,
    Gaussian range noise, intensity. `enabled=False` keeps every hit within hard_max_range_m."""

    enabled: bool = True
    range_sigma_m: float = 0.02          # Mid-40 range precision, 1 sigma
    angular_sigma_deg: float = 0.0       # beam pointing jitter (spec: < 0.1 deg accuracy)
    dropout_prob: float = 0.01           # returns lost at random, independent of geometry
    max_range_m: float = 90.0            # detection range at reference reflectivity, normal incidence
    reference_reflectivity: float = 0.1  # the spec's "90 m at 10 % reflectivity"
    detection_softness: float = 0.25     # width of the detection ramp, relative to the threshold
    min_range_m: float = 1.0             # blind zone
    hard_max_range_m: float = 260.0      # no return beyond this whatever the reflectivity
    default_reflectivity: float = 0.5    # for meshes without a given reflectivity
    intensity_falloff_m: float = 50.0    # intensity /= 1 + (range / falloff)^2; 0 = no falloff

    def validate(self) -> "LidarNoiseConfig":
        for key in ("range_sigma_m", "angular_sigma_deg", "min_range_m", "intensity_falloff_m"):
            if not getattr(self, key) >= 0:
                raise ValueError(f"noise.{key}: must be >= 0, got {getattr(self, key)}")
        for key in ("max_range_m", "reference_reflectivity", "hard_max_range_m",
                    "detection_softness"):
            if not getattr(self, key) > 0:
                raise ValueError(f"noise.{key}: must be > 0, got {getattr(self, key)}")
        if not 0 <= self.dropout_prob < 1:
            raise ValueError(f"noise.dropout_prob: must be in [0, 1), got {self.dropout_prob}")
        if not 0 <= self.default_reflectivity <= 1:
            raise ValueError(f"noise.default_reflectivity: must be in [0, 1], got "
                             f"{self.default_reflectivity}")
        if self.min_range_m >= self.hard_max_range_m:
            raise ValueError("noise.min_range_m: must be below noise.hard_max_range_m")
        return self


# Sensor models: one config class per model, holding only that model's keys. A model registers
# itself with `register_lidar_model`; a new model is a new class (here or in its own module that
# this one imports at the bottom), not an edit of the simulator: the rig builds every LiDAR through
# `LidarModelConfig.make_pattern`, whatever its model.
LIDAR_MODELS: dict[str, type] = {}


def register_lidar_model(cls):
    """Class decorator: make `cls` (a LidarModelConfig dataclass) selectable as `model: <name>`."""
    LIDAR_MODELS[cls.MODEL] = cls
    return cls


@dataclass
class LidarModelConfig:
    """Keys every LiDAR model has; subclasses add their own."""

    MODEL: ClassVar[str] = ""
    model: str = ""
    integration_s: float = 0.1           # frame integration time (0.1 s = 10 Hz frames)
    seed_offset: int = 0                 # decorrelates sensors that share a config and index
    noise: LidarNoiseConfig = field(default_factory=LidarNoiseConfig)

    def __post_init__(self):
        if not self.model:
            self.model = self.MODEL

    def validate(self) -> "LidarModelConfig":
        if self.model != self.MODEL:
            raise ValueError(f"lidar.model: {self.model!r} given to the {self.MODEL} schema")
        if not self.integration_s > 0:
            raise ValueError(f"lidar.integration_s: must be > 0, got {self.integration_s}")
        self.noise.validate()
        return self

    def make_pattern(self) -> "ScanPattern":  # pragma: no cover - every model overrides it
        raise NotImplementedError

    def in_fov(self, dirs: np.ndarray) -> np.ndarray:
        """Which unit directions (N, 3), sensor frame, lie inside the model's field of view
        (config validation: a LiDAR must see part of the capture area). Default: all of them."""
        return np.ones(len(dirs), dtype=bool)

    @classmethod
    def from_mapping(cls, data, path: str = "lidar", base: "LidarModelConfig | None" = None):
        """Build the config of the model `data` names (a mapping or a bare model name).

        A mapping without `model` overrides `base` (the rig's default LiDAR) key by key; with a
        `model` it starts from that model's defaults. Keys the model does not have are errors."""
        from sim.config import ConfigError, build_dataclass, to_plain

        if isinstance(data, LidarModelConfig):
            return data.validate()
        if isinstance(data, str):
            data = {"model": data}
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a model name or a mapping, got {data!r}")
        data = dict(data)
        if "model" not in data and base is not None:
            merged = to_plain(base)
            for key, value in data.items():
                if key == "noise" and isinstance(value, dict):
                    value = {**merged.get("noise", {}), **value}
                merged[key] = value
            data = merged
        model = data.get("model", "mid40")
        schema = LIDAR_MODELS.get(model) if isinstance(model, str) else None
        if schema is None:
            raise ConfigError(f"{path}.model: unknown model {model!r}; choose one of "
                              f"{sorted(LIDAR_MODELS)}")
        return build_dataclass(schema, data, path)


def _check_rate(cfg) -> None:
    if cfg.rate_hz is not None and not cfg.rate_hz > 0:
        raise ValueError(f"lidar.rate_hz: must be > 0 or null, got {cfg.rate_hz}")


def _window_in_fov(cfg, dirs: np.ndarray) -> np.ndarray:
    """Directions inside an azimuth x elevation window (multiline, random)."""
    az = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))
    el = np.degrees(np.arcsin(np.clip(dirs[:, 2], -1.0, 1.0)))
    lo, hi = cfg.vertical_fov_deg
    return (np.abs(az) <= cfg.horizontal_fov_deg / 2) & (el >= lo) & (el <= hi)


def _check_vertical_fov(cfg) -> None:
    lo, hi = (float(v) for v in cfg.vertical_fov_deg)
    if not -90 <= lo <= hi <= 90:
        raise ValueError(f"lidar.vertical_fov_deg: need -90 <= lowest <= highest <= 90, got "
                         f"{tuple(cfg.vertical_fov_deg)}")
    if not 0 < cfg.horizontal_fov_deg <= 360:
        raise ValueError(f"lidar.horizontal_fov_deg: must be in (0, 360], got "
                         f"{cfg.horizontal_fov_deg}")


@register_lidar_model
@dataclass
class Mid40Config(LidarModelConfig):
    """Livox Mid-40: one rosette unit (the paper's equation)."""

    MODEL: ClassVar[str] = "mid40"
    rate_hz: float | None = None         # points/s of the sensor; None = 100,000 per unit
    fov_deg: float = MID40_FOV_DEG       # circular FOV (full angle) of one unit
    rosette_k: float = ROSETTE_K
    rosette_step_rad: float = ROSETTE_STEP_RAD

    def unit_yaws(self) -> tuple[float, ...]:
        return (0.0,)

    def validate(self):
        super().validate()
        _check_rate(self)
        if not 0 < self.fov_deg < 170:
            raise ValueError(f"lidar.fov_deg: must be in (0, 170) degrees, got {self.fov_deg}")
        if not self.rosette_step_rad > 0:
            raise ValueError(f"lidar.rosette_step_rad: must be > 0, got {self.rosette_step_rad}")
        if not self.rosette_k > 0:
            raise ValueError(f"lidar.rosette_k: must be > 0, got {self.rosette_k}")
        return self

    def in_fov(self, dirs: np.ndarray) -> np.ndarray:
        inside = np.zeros(len(dirs), dtype=bool)
        for yaw in self.unit_yaws():  # a cone of half-angle fov/2 around each unit's boresight
            boresight = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
            inside |= dirs @ boresight >= math.cos(math.radians(self.fov_deg / 2))
        return inside

    def make_pattern(self) -> "ScanPattern":
        yaws = self.unit_yaws()
        total = self.rate_hz if self.rate_hz is not None else MID40_RATE_HZ * len(yaws)
        return RosettePattern(self.fov_deg, total / len(yaws), self.integration_s, self.rosette_k,
                              self.rosette_step_rad, yaws)


@register_lidar_model
@dataclass
class Mid100Config(Mid40Config):
    """Livox Mid-100: three Mid-40 units yawed about z."""

    MODEL: ClassVar[str] = "mid100"
    mid100_yaws_deg: tuple[float, ...] = MID100_YAWS_DEG

    def unit_yaws(self) -> tuple[float, ...]:
        return tuple(self.mid100_yaws_deg)

    def validate(self):
        super().validate()
        if len(self.mid100_yaws_deg) == 0:
            raise ValueError("lidar.mid100_yaws_deg: needs at least one unit")
        return self


@register_lidar_model
@dataclass
class MultilineConfig(LidarModelConfig):
    """Spinning multi-line LiDAR (Velodyne-like); its rate follows from channels x columns."""

    MODEL: ClassVar[str] = "multiline"
    channels: int = 32
    vertical_fov_deg: tuple[float, float] = (-25.0, 15.0)   # (lowest, highest)
    horizontal_fov_deg: float = 360.0                        # azimuth window centred on x
    horizontal_resolution_deg: float = 0.2

    def validate(self):
        super().validate()
        if int(self.channels) != self.channels or self.channels < 1:
            raise ValueError(f"lidar.channels: must be a positive integer, got {self.channels}")
        _check_vertical_fov(self)
        if not self.horizontal_resolution_deg > 0:
            raise ValueError(f"lidar.horizontal_resolution_deg: must be > 0, got "
                             f"{self.horizontal_resolution_deg}")
        return self

    def in_fov(self, dirs: np.ndarray) -> np.ndarray:
        return _window_in_fov(self, dirs)

    def make_pattern(self) -> "ScanPattern":
        return MultilinePattern(self.channels, tuple(self.vertical_fov_deg),
                                self.horizontal_fov_deg, self.horizontal_resolution_deg,
                                self.integration_s)


@register_lidar_model
@dataclass
class RandomLidarConfig(LidarModelConfig):
    """Uniform random directions over an azimuth x elevation window (the paper's supplementary
    comparison; the defaults cover a Mid-100's 98.4 x 38.4 deg at its 300,000 points/s)."""

    MODEL: ClassVar[str] = "random"
    rate_hz: float = 300_000.0
    vertical_fov_deg: tuple[float, float] = (-19.2, 19.2)
    horizontal_fov_deg: float = 98.4

    def validate(self):
        super().validate()
        _check_rate(self)
        _check_vertical_fov(self)
        return self

    def in_fov(self, dirs: np.ndarray) -> np.ndarray:
        return _window_in_fov(self, dirs)

    def make_pattern(self) -> "ScanPattern":
        return RandomPattern(self.horizontal_fov_deg, tuple(self.vertical_fov_deg), self.rate_hz,
                             self.integration_s)


def lidar_config(model: str = "mid40", **kwargs) -> LidarModelConfig:
    """The config of `model` with `kwargs` set (keys of other models are errors), validated."""
    return LidarModelConfig.from_mapping({"model": model, **kwargs}, "lidar")


# --- patterns ---------------------------------------------------------------------------------
@dataclass
class PatternBlock:
    """Rays of one emitter unit: sensor-frame directions = dirs @ rotation.T."""

    rotation: np.ndarray  # (3, 3) float64 unit frame -> sensor frame
    dirs: np.ndarray      # (n, 3) float32 unit directions in the unit's frame
    times: np.ndarray     # (n,) float32 seconds since the frame start
    # For static patterns: dirs == pattern.unit_table(unit)[offset:offset + n], which lets a Lidar
    # slice a cached world-frame copy of the table instead of rotating rays every frame.
    unit: int = -1
    offset: int = 0


class ScanPattern:
    """Base class: `blocks(rng)` gives the frame's rays per emitter unit."""

    integration_s: float = 0.1

    def blocks(self, rng: np.random.Generator) -> list[PatternBlock]:  # pragma: no cover
        raise NotImplementedError

    def unit_table(self, unit: int) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        """(rotation, full direction table) of a static unit (blocks with unit >= 0 slice it)."""
        raise NotImplementedError

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(dirs (N,3) float32 sensor frame, times (N,) float32) of one frame."""
        blocks = self.blocks(rng)
        dirs = np.concatenate([b.dirs @ b.rotation.T.astype(np.float32) for b in blocks])
        times = np.concatenate([b.times for b in blocks])
        return dirs.astype(np.float32), times.astype(np.float32)

    @property
    def num_rays(self) -> int:  # pragma: no cover
        raise NotImplementedError


def rosette_directions(n: np.ndarray, theta0: float = 0.0, fov_deg: float = MID40_FOV_DEG,
                       k: float = ROSETTE_K, step: float = ROSETTE_STEP_RAD) -> np.ndarray:
    """The paper's rosette, evaluated directly: unit directions (len(n), 3), Livox frame.

    theta = theta0 + step * n is the polar angle around the boresight x, r = alpha cos(k theta)
    the angle off the boresight (a negative r lies on the opposite side, as in polar coordinates).
    """
    theta = theta0 + step * np.asarray(n, dtype=np.float64)
    r = math.radians(fov_deg / 2) * np.cos(k * theta)
    sin_r = np.sin(r)
    return np.stack([np.cos(r), sin_r * np.cos(theta), sin_r * np.sin(theta)], axis=1)


@lru_cache(maxsize=8)
def _rosette_table(length: int, fov_deg: float, k: float, step: float) -> np.ndarray:
    """Read-only float32 rosette directions for n in [0, length), shared by all patterns (and so
    all LiDARs) with the same parameters."""
    table = rosette_directions(np.arange(length), 0.0, fov_deg, k, step).astype(np.float32)
    table.setflags(write=False)
    return table


class RosettePattern(ScanPattern):
    """Livox Mid-40 (one unit) or Mid-100 (units yawed about z) rosette pattern."""

    def __init__(self, fov_deg: float = MID40_FOV_DEG, rate_hz: float = MID40_RATE_HZ,
                 integration_s: float = 0.1, k: float = ROSETTE_K,
                 step_rad: float = ROSETTE_STEP_RAD, yaws_deg: tuple[float, ...] = (0.0,)):
        self.fov_deg, self.rate_hz, self.integration_s = float(fov_deg), float(rate_hz), \
            float(integration_s)
        self.k, self.step = float(k), float(step_rad)
        self.yaws_deg = tuple(float(y) for y in yaws_deg)
        self.points_per_unit = int(round(self.integration_s * self.rate_hz))
        if self.points_per_unit < 1:
            raise ValueError("lidar.integration_s: frame holds no points at this rate")
        # One period of the curve in points: k = p/q closes after theta = 2 pi q (at most).
        q = Fraction(self.k).limit_denominator(10_000).denominator
        self.period_points = int(math.ceil(2 * math.pi * q / self.step))
        self._table: np.ndarray | None = None
        self._times = (np.arange(self.points_per_unit) / self.rate_hz).astype(np.float32)
        self._unit_rotations = [rotation_z(math.radians(y)) for y in self.yaws_deg]

    @property
    def num_rays(self) -> int:
        return self.points_per_unit * len(self.yaws_deg)

    def table(self) -> np.ndarray:
        """Cached directions for n in [0, period + points_per_unit): any frame is a slice."""
        if self._table is None:
            self._table = _rosette_table(self.period_points + self.points_per_unit, self.fov_deg,
                                         self.k, self.step)
        return self._table

    def blocks(self, rng: np.random.Generator) -> list[PatternBlock]:
        table = self.table()
        out = []
        for unit, rot in enumerate(self._unit_rotations):
            n0 = int(rng.integers(0, self.period_points))  # theta0 = step * n0, per unit
            out.append(PatternBlock(rot, table[n0:n0 + self.points_per_unit], self._times,
                                    unit=unit, offset=n0))
        return out

    def unit_table(self, unit: int) -> tuple[np.ndarray, np.ndarray]:
        return self._unit_rotations[unit], self.table()


class MultilinePattern(ScanPattern):
    """Velodyne-like spinning LiDAR: `channels` rings evenly spread over the vertical FOV; one sweep
    of the horizontal FOV (counter-clockwise seen from above, from -hfov/2) per frame."""

    def __init__(self, channels: int = 32, vertical_fov_deg: tuple[float, float] = (-25.0, 15.0),
                 horizontal_fov_deg: float = 360.0, horizontal_resolution_deg: float = 0.2,
                 integration_s: float = 0.1):
        self.integration_s = float(integration_s)
        lo, hi = (math.radians(v) for v in vertical_fov_deg)
        elev = np.linspace(lo, hi, int(channels)) if channels > 1 else np.array([(lo + hi) / 2])
        hfov = math.radians(horizontal_fov_deg)
        columns = max(1, int(round(horizontal_fov_deg / horizontal_resolution_deg)))
        full_circle = horizontal_fov_deg >= 360.0
        # a full circle must not repeat its first column at +180 deg
        az = (-hfov / 2 + hfov * np.arange(columns) / columns if full_circle
              else np.linspace(-hfov / 2, hfov / 2, columns))
        el_grid, az_grid = np.meshgrid(elev, az)  # (columns, channels): column-major firing
        cos_el = np.cos(el_grid)
        dirs = np.stack([cos_el * np.cos(az_grid), cos_el * np.sin(az_grid), np.sin(el_grid)], -1)
        self._dirs = dirs.reshape(-1, 3).astype(np.float32)
        col_time = np.arange(columns) / columns * self.integration_s
        self._times = np.repeat(col_time, len(elev)).astype(np.float32)
        self.channels, self.columns = len(elev), columns

    @property
    def num_rays(self) -> int:
        return len(self._dirs)

    def blocks(self, rng: np.random.Generator) -> list[PatternBlock]:
        return [PatternBlock(np.eye(3), self._dirs, self._times, unit=0, offset=0)]

    def unit_table(self, unit: int) -> tuple[np.ndarray, np.ndarray]:
        return np.eye(3), self._dirs


class RandomPattern(ScanPattern):
    """Directions uniform in solid angle over an azimuth x elevation window, fresh every frame."""

    def __init__(self, horizontal_fov_deg: float = 38.4,
                 vertical_fov_deg: tuple[float, float] = (-19.2, 19.2),
                 rate_hz: float = MID40_RATE_HZ, integration_s: float = 0.1):
        self.integration_s = float(integration_s)
        self.half_h = math.radians(horizontal_fov_deg) / 2
        self.sin_lo, self.sin_hi = (math.sin(math.radians(v)) for v in vertical_fov_deg)
        self.n = int(round(rate_hz * integration_s))
        if self.n < 1:
            raise ValueError("lidar.integration_s: frame holds no points at this rate")
        self._times = (np.arange(self.n) / rate_hz).astype(np.float32)

    @property
    def num_rays(self) -> int:
        return self.n

    def blocks(self, rng: np.random.Generator) -> list[PatternBlock]:
        u = rng.random((self.n, 2), dtype=np.float32)
        az = (2 * u[:, 0] - 1) * self.half_h
        sin_el = self.sin_lo + (self.sin_hi - self.sin_lo) * u[:, 1]
        cos_el = np.sqrt(np.maximum(0.0, 1 - sin_el * sin_el))
        dirs = np.stack([cos_el * np.cos(az), cos_el * np.sin(az), sin_el], axis=1)
        return [PatternBlock(np.eye(3), dirs.astype(np.float32), self._times)]


def make_pattern(cfg: LidarModelConfig) -> ScanPattern:
    """The scan pattern a LiDAR model config describes (validated first)."""
    return cfg.validate().make_pattern()


def fov_coverage(dirs: np.ndarray, fov_deg: float = MID40_FOV_DEG, cell_deg: float = 0.5) -> float:
    """Fraction of cell_deg x cell_deg cells inside a circular FOV hit by at least one direction.

    Cells live on the (atan(y/x), atan(z/x)) angle plane of the sensor frame; a cell counts as
    inside when its centre is within fov/2 of the boresight.
    """
    dirs = np.asarray(dirs, dtype=np.float64)
    a = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))
    b = np.degrees(np.arctan2(dirs[:, 2], dirs[:, 0]))
    half = fov_deg / 2
    n = int(math.ceil(half / cell_deg))
    centres = (np.arange(-n, n) + 0.5) * cell_deg
    ca, cb = np.meshgrid(centres, centres, indexing="ij")
    inside = np.hypot(ca, cb) <= half
    ia = np.floor(a / cell_deg).astype(np.int64) + n
    ib = np.floor(b / cell_deg).astype(np.int64) + n
    ok = (ia >= 0) & (ia < 2 * n) & (ib >= 0) & (ib < 2 * n)
    hit = np.zeros_like(inside)
    hit[ia[ok], ib[ok]] = True
    return float((hit & inside).sum() / inside.sum())


# --- scanning ---------------------------------------------------------------------------------
@dataclass
class LidarScan:
    """Returns of one LiDAR frame (world frame); one row per point."""

    points: np.ndarray     # (N, 3) float32 world
    mesh_id: np.ndarray    # (N,) int32 index into the caster's mesh list
    prim_id: np.ndarray    # (N,) int32 triangle index inside that mesh
    range: np.ndarray      # (N,) float32 measured (noisy) range, metres
    intensity: np.ndarray  # (N,) float32 in [0, 1]
    ray_time: np.ndarray   # (N,) float32 seconds since the frame start
    lidar: str = ""

    def __len__(self) -> int:
        return int(self.points.shape[0])


def lidar_rng(seed: int, lidar_index: int, frame: int, seed_offset: int = 0) -> np.random.Generator:
    """The Generator of one (sensor, frame) scan: pattern start angles and noise."""
    return rng_for(seed, "lidar_scan", seed_offset, lidar_index, frame)


class Lidar:
    """A LiDAR at `pose` (4x4 sensor->world) scanning with `pattern` and return model `noise`."""

    def __init__(self, name: str, pose: np.ndarray, pattern: ScanPattern,
                 noise: LidarNoiseConfig | None = None):
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4):
            raise ValueError(f"lidar.pose: expected a 4x4 matrix, got shape {pose.shape}")
        R = pose[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
            raise ValueError("lidar.pose: rotation part is not a proper rotation")
        self.name, self.pose, self.pattern = name, pose, pattern
        self.seed_offset = 0  # see lidar_rng
        self.model_config: LidarModelConfig | None = None  # set by from_config (dataset metadata)
        self.noise = (noise or LidarNoiseConfig()).validate()
        self.origin = pose[:3, 3].astype(np.float32)
        self._world_tables: dict[int, np.ndarray] = {}
        self._tables_pose = pose.copy()

    @classmethod
    def from_config(cls, name: str, pose: np.ndarray, cfg: LidarModelConfig) -> "Lidar":
        lidar = cls(name, pose, make_pattern(cfg), cfg.noise)
        lidar.seed_offset = int(cfg.seed_offset)
        lidar.model_config = cfg
        return lidar

    def _world_table(self, unit: int) -> np.ndarray:
        """(M, 6) float32 [origin, world dir] copy of a static unit's table, built once."""
        table = self._world_tables.get(unit)
        if table is None:
            rotation, dirs = self.pattern.unit_table(unit)
            rot_t = (self.pose[:3, :3] @ rotation).T.astype(np.float32)
            table = np.concatenate([np.broadcast_to(self.origin, dirs.shape), dirs @ rot_t], 1)
            self._world_tables[unit] = table
        return table

    def world_rays(self, rng: np.random.Generator, reuse_buffer: bool = False,
                   out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(rays (N,6) float32 [origin, unit dir] world, times (N,)) of one frame.

        With `reuse_buffer` the arrays may be views of this Lidar's cached tables or buffers that
        its next call overwrites: read them, do not modify or keep them. With `out` (a float32
        (M, 6) array, M >= N) the rays are written into out[:N] and that view is returned: the
        rig scan fills one buffer for all sensors instead of concatenating copies.
        """
        if not np.array_equal(self.pose, self._tables_pose):  # pose changed: rebuild caches
            self._world_tables.clear()
            self._tables_pose = self.pose.copy()
            self.origin = self.pose[:3, 3].astype(np.float32)
        blocks = self.pattern.blocks(rng)
        n_total = sum(len(b.dirs) for b in blocks)
        if out is not None:
            if out.dtype != np.float32 or out.ndim != 2 or out.shape[1] != 6 or len(out) < n_total:
                raise ValueError(f"out: need a float32 (>={n_total}, 6) array, got "
                                 f"{out.dtype} {out.shape}")
            rays = out[:n_total]
        elif len(blocks) == 1 and blocks[0].unit >= 0 and not self._angular_noise:
            b = blocks[0]
            rays = self._world_table(b.unit)[b.offset:b.offset + len(b.dirs)]
            if not reuse_buffer:
                rays = rays.copy()
            return rays, (b.times if reuse_buffer else np.array(b.times, copy=True))
        else:
            rays = np.empty((n_total, 6), dtype=np.float32)
        R = self.pose[:3, :3]
        start = 0
        for b in blocks:
            stop = start + len(b.dirs)
            if b.unit >= 0:
                rays[start:stop] = self._world_table(b.unit)[b.offset:b.offset + len(b.dirs)]
            else:
                rays[start:stop, :3] = self.origin
                np.matmul(b.dirs, (R @ b.rotation).T.astype(np.float32), out=rays[start:stop, 3:])
            start = stop
        times = blocks[0].times if len(blocks) == 1 else np.concatenate([b.times for b in blocks])
        if self._angular_noise:
            d = rays[:, 3:]
            d += rng.standard_normal(d.shape, dtype=np.float32) * np.float32(
                math.radians(self.noise.angular_sigma_deg))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
        if reuse_buffer:
            return rays, times
        return rays, np.array(times, copy=True)

    @property
    def _angular_noise(self) -> bool:
        return self.noise.enabled and self.noise.angular_sigma_deg > 0

    def scan(self, caster: Raycaster, rng: np.random.Generator,
             reflectivity: np.ndarray | None = None) -> LidarScan:
        """One frame: rays from the sensor origin, first hits, return model. Misses give no point.

        `reflectivity`: (num_meshes,) values in [0, 1] indexed by mesh id (None: the default).
        """
        rays, times = self.world_rays(rng, reuse_buffer=True)
        hits = caster.cast_rays6(rays)
        return returns_from_hits(self, rays, times, hits, rng, reflectivity, caster.num_meshes)


def scan_rig(lidars: list[Lidar], caster: Raycaster, rngs: list[np.random.Generator],
             reflectivity: np.ndarray | None = None) -> list[LidarScan]:
    """Scan several LiDARs with one batched cast (fewer, larger backend calls); same results as
    calling `Lidar.scan` on each with the same Generators."""
    if len(rngs) != len(lidars):
        raise ValueError(f"rngs: {len(rngs)} generators for {len(lidars)} lidars")
    # one buffer for all sensors' rays (views of it per sensor): one backend call, no concatenation
    rays = np.empty((sum(lid.pattern.num_rays for lid in lidars), 6), dtype=np.float32)
    per, start = [], 0
    for lid, rng in zip(lidars, rngs):
        r, times = lid.world_rays(rng, reuse_buffer=True, out=rays[start:])
        per.append((r, times))
        start += len(r)
    rays = rays[:start]
    hits = caster.cast_rays6(rays)
    scans, start = [], 0
    for lid, rng, (r, times) in zip(lidars, rngs, per):
        stop = start + len(r)
        part = RayHits(hits.t[start:stop], hits.mesh_id[start:stop], hits.prim_id[start:stop],
                       hits.normal[start:stop])
        scans.append(returns_from_hits(lid, r, times, part, rng, reflectivity, caster.num_meshes))
        start = stop
    return scans


def _reflectivity_table(reflectivity, num_meshes: int, default: float) -> np.ndarray:
    if reflectivity is None:
        return np.full(max(num_meshes, 1), default, dtype=np.float32)
    table = np.asarray(reflectivity, dtype=np.float32).reshape(-1)
    if len(table) < num_meshes:
        raise ValueError(f"reflectivity: {len(table)} values for {num_meshes} meshes")
    if np.any((table < 0) | (table > 1)):
        raise ValueError("reflectivity: values must be in [0, 1]")
    return table


def returns_from_hits(lidar: Lidar, rays: np.ndarray, times: np.ndarray, hits: RayHits,
                      rng: np.random.Generator, reflectivity=None,
                      num_meshes: int | None = None) -> LidarScan:
    """Apply the return model (docs/sensors.md) to first hits of unit-direction rays (N, 6)."""
    nz = lidar.noise
    t = hits.t
    # np.take on rows is several times faster than fancy indexing: this is the scan's hot path
    idx = np.flatnonzero((t >= nz.min_range_m) & (t <= nz.hard_max_range_m))  # inf fails
    r = np.take(t, idx)
    mesh_id = np.take(hits.mesh_id, idx)
    rows = np.take(rays, idx, axis=0)
    nrm = np.take(hits.normal, idx, axis=0)
    cos_inc = rows[:, 3] * nrm[:, 0]  # column products beat einsum here (hot path)
    cos_inc += rows[:, 4] * nrm[:, 1]
    cos_inc += rows[:, 5] * nrm[:, 2]
    np.abs(cos_inc, out=cos_inc)
    if reflectivity is None:
        signal = cos_inc * np.float32(nz.default_reflectivity)
    else:
        if num_meshes is None:
            num_meshes = int(mesh_id.max(initial=-1)) + 1
        signal = cos_inc * _reflectivity_table(reflectivity, num_meshes,
                                               nz.default_reflectivity)[mesh_id]
    if nz.enabled:
        # detection: received power ~ rho cos(inc) / range^2 against the spec's threshold
        # (reference reflectivity at max range, normal incidence), with a linear ramp of relative
        # width `detection_softness` around it; then independent random dropout.
        soft = nz.detection_softness
        threshold = nz.reference_reflectivity / nz.max_range_m ** 2
        a = np.float32(1 / (2 * soft * threshold))        # p = (ratio - (1 - soft)) / (2 soft)
        b = np.float32((1 - soft) / (2 * soft))
        p_detect = signal / (r * r)
        p_detect *= a
        p_detect -= b
        np.clip(p_detect, 0, 1, out=p_detect)
        p_detect *= np.float32(1 - nz.dropout_prob)
        keep = np.flatnonzero(rng.random(len(idx), dtype=np.float32) < p_detect)
        idx, r, mesh_id, signal = (np.take(a, keep) for a in (idx, r, mesh_id, signal))
        rows = np.take(rows, keep, axis=0)
        if nz.range_sigma_m > 0:
            r += normal_f32(rng, len(r), nz.range_sigma_m)  # r is a fresh array (np.take)
    # column by column: a broadcast (n, 3) product over strided views is ~3x slower (hot path)
    points = np.empty((len(r), 3), dtype=np.float32)
    for k in range(3):
        np.multiply(rows[:, 3 + k], r, out=points[:, k])
        points[:, k] += rows[:, k]
    intensity = signal
    if nz.intensity_falloff_m > 0:
        intensity = signal / (1 + (r * np.float32(1 / nz.intensity_falloff_m)) ** 2)
    # rho <= 1, cos <= 1, falloff <= 1: intensity is already in [0, 1]
    return LidarScan(points=points, mesh_id=mesh_id, prim_id=np.take(hits.prim_id, idx), range=r,
                     intensity=intensity, ray_time=np.take(times, idx), lidar=lidar.name)


# --- the paper's depth-image sampling ---------------------------------------------------------
# Camera (OpenCV) axes expressed in the Livox sensor frame: right = -y, down = -z, forward = x.
_CAM_FROM_SENSOR = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def virtual_depth_camera(lidar: Lidar, sensor_dirs: np.ndarray, pixel_deg: float = 0.05) -> Camera:
    """A pinhole camera at the LiDAR pose, looking along its x axis, whose image covers all of
    `sensor_dirs` with pixels of `pixel_deg` at the image centre."""
    if not pixel_deg > 0:
        raise ValueError(f"pixel_deg: must be > 0, got {pixel_deg}")
    cam_dirs = sensor_dirs.astype(np.float64) @ _CAM_FROM_SENSOR.T
    if np.any(cam_dirs[:, 2] < math.cos(math.radians(75))):
        raise ValueError(f"lidar {lidar.name!r}: pattern wider than +-75 deg off the boresight "
                         "cannot be sampled from one pinhole depth image")
    tan_x = np.abs(cam_dirs[:, 0] / cam_dirs[:, 2]).max()
    tan_y = np.abs(cam_dirs[:, 1] / cam_dirs[:, 2]).max()
    f = 1.0 / math.tan(math.radians(pixel_deg))
    width = 2 * int(math.ceil(f * tan_x)) + 3
    height = 2 * int(math.ceil(f * tan_y)) + 3
    R_world_to_cam = _CAM_FROM_SENSOR @ lidar.pose[:3, :3].T
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
    return Camera(K=K, R=R_world_to_cam, t=-R_world_to_cam @ lidar.pose[:3, 3], width=width,
                  height=height, name=f"{lidar.name}_depth")


def depth_image_hits(lidar: Lidar, caster: Raycaster, rays: np.ndarray, pixel_deg: float = 0.05,
                     interpolation: str = "nearest") -> RayHits:
    """First hits of `rays` (N, 6) read from a dense depth image instead of cast one by one.

    The image is ray cast from a virtual pinhole camera at the LiDAR pose covering the rays, with
    pixels of `pixel_deg`; each ray takes the depth of its nearest pixel, or ("bilinear") the
    inverse-depth interpolation of its 4 neighbours where all 4 hit the same mesh (1/z is affine
    across a planar face, so this is exact inside a face). Mesh, triangle and normal come from
    the nearest pixel.
    """
    if interpolation not in ("nearest", "bilinear"):
        raise ValueError(f"interpolation: must be 'nearest' or 'bilinear', got {interpolation!r}")
    world_dirs = rays[:, 3:].astype(np.float64)
    cam = virtual_depth_camera(lidar, world_dirs @ lidar.pose[:3, :3], pixel_deg)
    # dense depth image by ray casting the pixel grid (z-depth = t * cos(angle to the axis))
    uu, vv = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    pix_dirs = cam.pixel_rays(np.stack([uu, vv], -1).reshape(-1, 2), undistort=False)
    img_hits = caster.cast(np.broadcast_to(lidar.origin, pix_dirs.shape), pix_dirs)
    axis = cam.R[2]
    depth = img_hits.t * (pix_dirs @ axis)  # inf on miss
    W = cam.width

    uv, _ = cam.project(lidar.origin.astype(np.float64) + world_dirs, distort=False)
    cos_axis = world_dirs @ axis
    nearest = np.rint(uv[:, 1]).astype(np.int64) * W + np.rint(uv[:, 0]).astype(np.int64)
    z = depth[nearest]
    mesh_id = img_hits.mesh_id[nearest]
    if interpolation == "bilinear":
        u0 = np.floor(uv[:, 0]).astype(np.int64)
        v0 = np.floor(uv[:, 1]).astype(np.int64)
        fu, fv = uv[:, 0] - u0, uv[:, 1] - v0
        base = v0 * W + u0
        taps = [(base, (1 - fu) * (1 - fv)), (base + 1, fu * (1 - fv)),
                (base + W, (1 - fu) * fv), (base + W + 1, fu * fv)]
        same = np.ones(len(z), dtype=bool)
        for flat, _ in taps:
            same &= (img_hits.mesh_id[flat] == mesh_id) & np.isfinite(depth[flat])
        inv = sum(np.where(same, 1.0 / np.where(same, depth[flat], 1.0), 0.0) * w
                  for flat, w in taps)
        z = np.where(same, 1.0 / np.where(same, inv, 1.0), z)
    t = np.where(mesh_id >= 0, z / cos_axis, np.inf).astype(np.float32)
    return RayHits(t=t, mesh_id=mesh_id, prim_id=img_hits.prim_id[nearest],
                   normal=img_hits.normal[nearest])


def scan_depth_image(lidar: Lidar, caster: Raycaster, rng: np.random.Generator,
                     reflectivity=None, pixel_deg: float = 0.05,
                     interpolation: str = "nearest") -> LidarScan:
    """The paper's way: the pattern's rays read from a dense depth image (`depth_image_hits`),
    then the same return model as `Lidar.scan`. It uses the rng exactly as `scan` does, so the
    same seed gives the same rays and, with the same hits, the same returns."""
    rays, times = lidar.world_rays(rng)
    hits = depth_image_hits(lidar, caster, rays, pixel_deg, interpolation)
    return returns_from_hits(lidar, rays, times, hits, rng, reflectivity, caster.num_meshes)
