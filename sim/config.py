"""Structured configuration: schemas (dataclasses) for every config group and one up-front validator.

Hydra composes `conf/` into a plain mapping; `load_config` turns it into typed dataclasses and checks
every key and value before any work starts. Any problem stops with one line, `ConfigError:
<dotted.key>: <reason>`, instead of a traceback from deep inside a run. Each module that owns
settings (avatars, motion, scene, lidar, render) defines its own dataclass; this module composes them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.clutter import ClutterConfig
# The typed loader (mapping -> dataclass, unknown-key and type checks, per-class validate()) lives
# in sim.typed_config so the pipeline's sections use the same one; re-exported here.
from sim.typed_config import ConfigError, build_dataclass, to_plain  # noqa: F401


# ---------------------------------------------------------------------------------------------
# Schemas owned by this module: rig, labels, output, top level
# ---------------------------------------------------------------------------------------------
# A node's `camera` / `lidar` key: missing means the rig's default (rig.camera, the `lidar` group).
DEFAULT_SENSOR = "default"


@dataclass
class ExtrinsicsConfig:
    """A camera's full extrinsics, OpenCV convention: X_cam = R X_world + t."""
    R: list[list[float]]
    t: list[float]

    def validate(self):
        R = np.asarray(self.R, dtype=np.float64)
        if R.shape != (3, 3):
            raise ValueError(f"R: expected a 3x3 matrix, got shape {R.shape}")
        if len(self.t) != 3:
            raise ValueError("t: expected [x, y, z]")
        check_rotation(R, "R")


def check_rotation(R, key: str, atol: float = 1e-4) -> None:
    """ValueError naming `key` unless R is a proper rotation (orthonormal, det +1)."""
    R = np.asarray(R, dtype=np.float64)
    if not np.all(np.isfinite(R)):
        raise ValueError(f"{key}: holds NaN or infinite values")
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if err > atol or abs(det - 1.0) > atol:
        raise ValueError(f"{key}: not a rotation matrix (max |R R^T - I| = {err:.3g}, det = {det:.4g})")


@dataclass
class NodeConfig:
    """One sensor node: a pole with a camera and/or a LiDAR.

    Pose: `position` + `target` (the camera looks at the target, image up = world up), or the
    camera's full `extrinsics` (R, t). The LiDAR sits `lidar_offset` (world frame) from the camera
    centre and is aimed at the same target (with extrinsics: along the optical axis), unless
    `lidar_pose` (4x4 sensor -> world) gives its pose. `camera` / `lidar`: missing = the rig's
    default (rig.camera, the `lidar` group), null = no such sensor, a mapping = the default with
    these keys changed (a LiDAR mapping with `model` starts from that model's defaults instead)."""
    name: str
    position: list[float] | None = None
    target: list[float] | None = None
    extrinsics: ExtrinsicsConfig | None = None
    lidar_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.15])  # LiDAR above the camera
    lidar_pose: list[list[float]] | None = None
    camera: Any = DEFAULT_SENSOR
    lidar: Any = DEFAULT_SENSOR

    def validate(self):
        if self.extrinsics is not None:
            if self.position is not None:
                raise ValueError("position: give either position + target or extrinsics, not both")
        elif self.position is None or self.target is None:
            raise ValueError(f"position: node {self.name} needs position + target, or extrinsics")
        for key in ("position", "target", "lidar_offset"):
            if getattr(self, key) is not None and len(getattr(self, key)) != 3:
                raise ValueError(f"{key}: expected [x, y, z]")
        centre = self.centre()
        if centre[2] <= 0.0:
            key = "position" if self.extrinsics is None else "extrinsics.t"
            raise ValueError(f"{key}: z={centre[2]:g} puts the sensors at or below the ground")
        if self.lidar_pose is not None:
            T = np.asarray(self.lidar_pose, dtype=np.float64)
            if T.shape != (4, 4):
                raise ValueError(f"lidar_pose: expected a 4x4 sensor->world matrix, got shape {T.shape}")
            check_rotation(T[:3, :3], "lidar_pose")
            if T[2, 3] <= 0.0:
                raise ValueError("lidar_pose: puts the LiDAR at or below the ground")
        elif centre[2] + self.lidar_offset[2] <= 0.0:
            raise ValueError("lidar_offset: puts the LiDAR at or below the ground")
        if self.extrinsics is None and np.linalg.norm(np.subtract(self.target, self.position)) < 0.1:
            raise ValueError("target: coincides with position")
        if self.camera is None and self.lidar is None:
            raise ValueError(f"camera: node {self.name} has neither a camera nor a LiDAR "
                             "(camera: null and lidar: null)")
        if not (self.camera in (None, DEFAULT_SENSOR) or isinstance(self.camera, (dict, CameraConfig))):
            raise ValueError(f"camera: expected a mapping of camera keys, null (no camera) or "
                             f"nothing (the rig's camera), got {self.camera!r}")
        if not (self.lidar is None or isinstance(self.lidar, (str, dict)) or hasattr(self.lidar, "make_pattern")):
            raise ValueError(f"lidar: expected a model name, a mapping, null (no LiDAR) or nothing "
                             f"(the lidar group), got {self.lidar!r}")

    def centre(self) -> np.ndarray:
        """Camera centre (world): `position`, or -R^T t of the extrinsics."""
        if self.extrinsics is not None:
            R = np.asarray(self.extrinsics.R, dtype=np.float64)
            return -R.T @ np.asarray(self.extrinsics.t, dtype=np.float64)
        return np.asarray(self.position, dtype=np.float64)

    def aim(self) -> np.ndarray:
        """The point the node is aimed at: `target`, or 10 m along the camera's optical axis."""
        if self.extrinsics is not None and self.target is None:
            return self.centre() + 10.0 * np.asarray(self.extrinsics.R, dtype=np.float64)[2]
        return np.asarray(self.target, dtype=np.float64)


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
class RandomRigConfig:
    """Ranges `rig=random` draws a rig from (sim/rigs/random_rig.py; docs/configs.md)."""
    nodes: list[int] = field(default_factory=lambda: [2, 6])               # node count, inclusive
    distance_m: list[float] = field(default_factory=lambda: [1.0, 6.0])    # beyond the area's edge
    height_m: list[float] = field(default_factory=lambda: [0.8, 4.0])      # camera height
    target_height_m: list[float] = field(default_factory=lambda: [0.5, 1.3])
    target_spread: float = 0.5           # aim within this fraction of the area around its centre
    hfov_deg: list[float] = field(default_factory=lambda: [45.0, 100.0])   # horizontal FOV
    resolutions: list[list[int]] = field(default_factory=lambda: [[640, 480], [1280, 720],
                                                                  [1920, 1080], [2048, 1536]])
    principal_jitter: float = 0.02       # principal point offset, fraction of the image size
    distortion_prob: float = 0.5         # chance a camera has lens distortion
    k1: list[float] = field(default_factory=lambda: [-0.3, 0.1])
    k2: list[float] = field(default_factory=lambda: [-0.05, 0.1])
    p: list[float] = field(default_factory=lambda: [-0.001, 0.001])        # p1, p2
    lidar_models: dict = field(default_factory=lambda: {"mid40": 1.0, "mid100": 1.0,
                                                        "multiline": 1.0})
    seed_offset: int = 0                 # a different rig for the same sequence seed
    # set: every sequence draws the rig of this seed instead of its own, so all splits of a study
    # (e.g. an adaptation target, study.target_rig) share one drawn rig; null: one rig per sequence
    rig_seed: int | None = None

    def validate(self):
        if self.rig_seed is not None and (isinstance(self.rig_seed, bool) or not isinstance(self.rig_seed, int)
                                          or self.rig_seed < 0):
            raise ValueError(f"rig_seed: expected null or an integer >= 0, got {self.rig_seed!r}")
        lo, hi = self.nodes if len(self.nodes) == 2 else (0, -1)
        if not 1 <= lo <= hi:
            raise ValueError(f"nodes: expected [min, max] with 1 <= min <= max, got {self.nodes}")
        for key in ("distance_m", "height_m", "target_height_m", "hfov_deg", "k1", "k2", "p"):
            r = getattr(self, key)
            if len(r) != 2 or r[0] > r[1]:
                raise ValueError(f"{key}: expected a range [low, high] with low <= high, got {r}")
        if self.height_m[0] <= 0 or self.distance_m[0] < 0:
            raise ValueError("height_m: heights must be > 0 and distances >= 0")
        if not (0 < self.hfov_deg[0] and self.hfov_deg[1] < 170):
            raise ValueError(f"hfov_deg: must lie in (0, 170), got {self.hfov_deg}")
        if not self.resolutions or any(len(r) != 2 or min(r) < 1 for r in self.resolutions):
            raise ValueError("resolutions: expected a list of [width, height]")
        if not 0 <= self.distortion_prob <= 1 or not 0 <= self.target_spread <= 1:
            raise ValueError("distortion_prob: must be in [0, 1]")
        from sim.lidar import LIDAR_MODELS

        for model, weight in self.lidar_models.items():
            if model != "none" and model not in LIDAR_MODELS:
                raise ValueError(f"lidar_models.{model}: unknown model; choose from "
                                 f"{sorted(LIDAR_MODELS) + ['none']}")
            if not isinstance(weight, (int, float)) or weight < 0:
                raise ValueError(f"lidar_models.{model}: weight must be a number >= 0")
        if sum(self.lidar_models.values()) <= 0:
            raise ValueError("lidar_models: needs a model with a positive weight")


@dataclass
class RigConfig:
    name: str
    bounds: list[float]
    num_people: int
    nodes: list[NodeConfig] = field(default_factory=list)
    camera: CameraConfig = field(default_factory=CameraConfig)
    props: list[str] = field(default_factory=list)
    clutter: ClutterConfig = field(default_factory=ClutterConfig)   # seeded static clutter (sim/clutter.py)
    random: RandomRigConfig | None = None   # set: `nodes` are drawn per sequence seed (rig=random)

    def validate(self):
        if len(self.bounds) != 4 or not (self.bounds[0] < self.bounds[1] and self.bounds[2] < self.bounds[3]):
            raise ValueError("bounds: expected [xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax")
        if self.num_people <= 0:
            raise ValueError(f"num_people: must be at least 1, got {self.num_people}")
        if self.random is not None and self.nodes:
            raise ValueError("nodes: a random rig draws its nodes; give either nodes or random")
        if not self.nodes and self.random is None:
            raise ValueError("nodes: a rig needs at least one sensor node")
        names = [n.name for n in self.nodes]
        if len(set(names)) != len(names):
            raise ValueError(f"nodes: duplicate node names {names}")


@dataclass
class LabelConfig:
    det2d_sigma_px: float = 2.7      # refitted to the embedded 2D estimator (docs/pose.md)
    det2d_outlier_prob: float = 0.02
    det2d_swap_prob: float = 0.03
    det2d_miss_occluded_prob: float = 0.5
    det2d_miss_prob: float = 0.001
    det2d_false_positive_rate: float = 0.2   # mean false positives per view and frame (Poisson)
    occlusion_tolerance_m: float = 0.05
    box_margin_m: float = 0.0
    # which 2D detections the dataset holds: the simulator writes the noise model's; a dataset with
    # the estimator's is made from one by `python -m pipeline.pose2d.fill` (sim never runs the model)
    det2d_source: str = "noise_model"

    def validate(self):
        if self.det2d_source != "noise_model":
            raise ValueError(f"det2d_source: the simulator writes 'noise_model' detections; for the 2D "
                             f"estimator's, run `python -m pipeline.pose2d.fill DATASET --out NEW` on its "
                             f"dataset (got {self.det2d_source!r})")
        if self.det2d_sigma_px < 0:
            raise ValueError("det2d_sigma_px: must be >= 0")
        for key in ("det2d_outlier_prob", "det2d_swap_prob", "det2d_miss_occluded_prob", "det2d_miss_prob"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"{key}: a probability must be in [0, 1]")
        if not self.det2d_false_positive_rate >= 0:
            raise ValueError("det2d_false_positive_rate: must be >= 0 (false positives per view and frame)")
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
    """One split the DVC `simulate` stage writes (sim/stage.py). Besides its seed and frame count a
    split may change any part of the config: a group by option name (`rig: panoptic`, as on the
    command line: the option's own defaults, e.g. the panoptic rig's Mid-40s, come with it) or by
    a mapping of keys merged into that section (`render: {scale: 0.5}`), `num_people`, and any
    dotted key in `set` (`{rig.nodes.0.lidar: mid100, lidar.noise.range_sigma_m: 0.03}`)."""
    seed: int
    frames: int
    images: bool = True    # false: no camera images for this split, whatever `render` says
    rig: Any = None
    lidar: Any = None
    avatars: Any = None
    motion: Any = None
    render: Any = None
    labels: Any = None
    num_people: int | None = None   # shorthand for set: {rig.num_people: N}
    set: dict = field(default_factory=dict)

    def validate(self):
        from pathlib import Path

        conf = Path(__file__).resolve().parents[1] / "conf"
        for group in SPLIT_GROUPS:
            value = getattr(self, group)
            if value is None or isinstance(value, dict):
                continue
            options = sorted(p.stem for p in (conf / group).glob("*.yaml"))
            if not isinstance(value, str) or value not in options:
                raise ValueError(f"{group}: unknown {group} option {value!r} (conf/{group}: "
                                 f"{', '.join(options)}; or a mapping of {group} keys)")
        if self.num_people is not None and self.num_people < 1:
            raise ValueError(f"num_people: must be at least 1, got {self.num_people}")
        for key in self.set:
            if not isinstance(key, str) or not key or key.split(".")[0] in ("splits", "hydra"):
                raise ValueError(f"set.{key}: not a settable config key")


# Config groups a split may select by option name (SplitConfig).
SPLIT_GROUPS = ("rig", "lidar", "avatars", "motion", "render", "labels")


def _section_schemas() -> dict[str, type]:
    """Schemas of the sections owned by other modules (imported lazily: heavy dependencies).
    `lidar` is a LidarModelConfig: its `model` key picks the schema (sim/lidar.py)."""
    from sim.avatars import AvatarConfig
    from sim.lidar import LidarModelConfig
    from sim.motion import MotionConfig
    from sim.render import RenderConfig

    return {"avatars": AvatarConfig, "motion": MotionConfig, "lidar": LidarModelConfig, "render": RenderConfig}


# Where the study's simulated splits live unless told otherwise (conf/config.yaml: paths.sim): the
# default of the code (python -m sim.stage --out-root, the pose stage's datasets).
SIM_ROOT = "data/sim"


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
    out: str = f"{SIM_ROOT}/default"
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


# Config groups of which a run uses exactly one option.
SINGLE_CHOICE_GROUPS = ("rig", "lidar", "avatars", "motion", "render", "labels", "output")


def check_group_overrides(overrides) -> None:
    """Refuse `lidar=[mid40,mid100]` and the like: Hydra merges the listed options into one config
    (the last model wins, with keys of the others), which silently is not what was asked."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    args = [a for a in overrides if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(args)
    except Exception:  # syntax errors: Hydra reports them itself
        return
    for o in parsed:
        group = o.key_or_group.lstrip("+~")
        if group in SINGLE_CHOICE_GROUPS and isinstance(o.value(), list):
            raise ConfigError(f"{o.input_line}: selects several {group} options, which would be "
                              f"merged into one; pick one (a sweep is -m {group}=a,b), and give "
                              f"nodes their own sensors under rig.nodes[i].lidar / .camera")


# Sections of the composed config that belong to the pipeline, not the simulator.
PIPELINE_SECTIONS = ("detect", "pose", "pose_runs", "study")
# Locations of datasets, checkpoints and metrics: the other sections (and dvc.yaml) interpolate
# them (${paths.sim}/train); the simulator reads only the resolved values.
PATHS_SECTION = "paths"


def _simulator_key(key) -> bool:
    """A top-level key the simulator validates: not a pipeline section, not Hydra's or `paths`, and
    not an experiment's own list of splits (`<name>_splits`, read by `python -m sim.stage --section`)."""
    return key not in PIPELINE_SECTIONS and key not in ("hydra", PATHS_SECTION) and not str(key).endswith("_splits")


def load_config(cfg) -> SimConfig:
    """Validate a composed config (DictConfig or mapping) into a SimConfig; raises ConfigError."""
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    data = {k: v for k, v in dict(cfg).items() if _simulator_key(k)}
    for key in ("rig", "lidar", "avatars", "motion", "render"):
        if key not in data:
            raise ConfigError(f"{key}: missing config section")
    sections = _section_schemas()
    for key, schema in sections.items():
        if hasattr(schema, "from_mapping"):
            data[key] = schema.from_mapping(data[key], key)
        else:
            data[key] = build_dataclass(schema, data[key], key)
    sim_cfg = build_dataclass(SimConfig, data, "")
    for name, split in sim_cfg.splits.items():
        build_dataclass(SplitConfig, split, f"splits.{name}")
    if sim_cfg.rig.random is not None:  # rig=random: this sequence's rig, drawn from its seed
        from sim.rigs.random_rig import draw_random_nodes

        sim_cfg.rig.nodes = draw_random_nodes(sim_cfg.rig, sim_cfg.seed)
        sim_cfg.rig.random = None  # the drawn nodes are the rig now (and what meta.json records)
    check_node_sensors(sim_cfg)
    check_cameras_see_scene(sim_cfg.rig)
    check_lidars_see_scene(sim_cfg)
    return sim_cfg


def check_node_sensors(cfg: SimConfig) -> None:
    """Resolve every node's camera and LiDAR config (naming the node's key on any problem)."""
    from sim.rigs import node_camera_config, node_lidar_config

    cameras = []
    for i in range(len(cfg.rig.nodes)):
        cam = node_camera_config(cfg.rig, i)
        node_lidar_config(cfg.rig, i, cfg.lidar)
        if cam is not None:
            cameras.append(cam)
    if not cameras:
        return  # a LiDAR-only rig: nothing to render
    if (cfg.render.width is not None or cfg.render.height is not None) and \
            len({(c.width, c.height) for c in cameras}) > 1:
        raise ConfigError("render.width: the rig's cameras have different resolutions; size their "
                          "images with render.scale instead")


def check_cameras_see_scene(rig: RigConfig) -> None:
    """Each camera must see some part of the scene volume (bounds x [0, 2] m height)."""
    from sim.rigs import build_cameras

    xmin, xmax, ymin, ymax = rig.bounds
    gx, gy, gz = np.meshgrid(np.linspace(xmin, xmax, 9), np.linspace(ymin, ymax, 9), [0.0, 1.0, 2.0])
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    cameras = {cam.name: cam for cam in build_cameras(rig)}
    for i, node in enumerate(rig.nodes):
        cam = cameras.get(node.name)
        if cam is None:
            continue
        uv, depth = cam.project(pts, distort=False)
        if not np.any(cam.in_image(uv) & (depth > 0)):
            key = "target" if node.extrinsics is None else "extrinsics"
            raise ConfigError(f"rig.nodes[{i}].{key}: camera {cam.name} does not see the scene bounds")


def check_lidars_see_scene(cfg: SimConfig) -> None:
    """Each LiDAR's field of view must take in some part of the scene volume (bounds x [0, 2] m):
    a sensor aimed away would record nothing of the people. From the model's angular window
    (LidarModelConfig.in_fov), without building its pattern."""
    from sim.rigs import node_lidar_config, node_lidar_pose

    xmin, xmax, ymin, ymax = cfg.rig.bounds
    gx, gy, gz = np.meshgrid(np.linspace(xmin, xmax, 17), np.linspace(ymin, ymax, 17), np.linspace(0, 2, 5))
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    for i, node in enumerate(cfg.rig.nodes):
        lcfg = node_lidar_config(cfg.rig, i, cfg.lidar)
        if lcfg is None:
            continue
        pose = node_lidar_pose(node)
        d = (pts - pose[:3, 3]) @ pose[:3, :3]  # sensor frame
        n = np.linalg.norm(d, axis=1)
        ok = n > 1e-6
        if not np.any(lcfg.in_fov(d[ok] / n[ok, None])):
            key = "lidar_pose" if node.lidar_pose is not None else (
                "target" if node.extrinsics is None or node.target is not None else "extrinsics")
            raise ConfigError(f"rig.nodes[{i}].{key}: LiDAR {node.name} ({lcfg.model}) sees nothing of "
                              "the capture area (bounds x 0-2 m)")
