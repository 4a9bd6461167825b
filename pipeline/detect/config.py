"""Settings of the detection stage: the learned PointPillars detector, its training, and the
clustering baseline. Plain dataclasses (the lead composes them into the Hydra structured config);
every field has a default and `validate()` raises sim.config.ConfigError("<key>: <reason>"), a
ValueError."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sim.typed_config import ConfigError, build_dataclass

METHODS = ("pointpillars", "cluster")
DENSITY_FEATURES = ("count", "relative")


@dataclass
class ClusterConfig:
    """Non-learned baseline: ground removal + Euclidean clustering + box fit + size filter."""
    ground_threshold: float = 0.12      # m above the estimated ground plane that count as ground
    cluster_radius: float = 0.25        # m; points closer than this join one cluster (single linkage)
    body_min_height: float = 0.6        # m; clustering uses points above this (torsos), so people
                                        # touching low clutter (benches, bags) stay separate
    min_points: int = 15                # clusters with fewer points are dropped as noise
    min_height: float = 0.9             # m, top of the cluster above ground
    max_height: float = 2.4
    min_footprint: float = 0.15         # m, larger BEV side of the fitted box
    max_footprint: float = 1.5
    max_bottom: float = 0.6             # m above ground: a person stands on the floor
    box_margin: float = 0.05            # m added to each side of the fitted box

    def validate(self) -> "ClusterConfig":
        for name in ("ground_threshold", "cluster_radius", "body_min_height", "min_height", "max_height",
                     "min_footprint", "max_footprint"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"detect.cluster.{name}: must be > 0, got {getattr(self, name)}")
        if self.min_points < 1:
            raise ConfigError(f"detect.cluster.min_points: must be >= 1, got {self.min_points}")
        if self.body_min_height >= self.min_height:
            raise ConfigError("detect.cluster.body_min_height: must be < min_height")
        if self.min_height >= self.max_height:
            raise ConfigError("detect.cluster.min_height: must be < max_height")
        if self.min_footprint >= self.max_footprint:
            raise ConfigError("detect.cluster.min_footprint: must be < max_footprint")
        if self.box_margin < 0:
            raise ConfigError(f"detect.cluster.box_margin: must be >= 0, got {self.box_margin}")
        return self


@dataclass
class RefinerConfig:
    """The second-stage box refiner (pipeline.detect.refine_net); composed under detect.refiner."""
    enabled: bool = True            # train it in detect_train and apply it after PointPillars
    epochs: int = 80               # x persons / batch_size steps (600 persons: 9 per epoch)
    batch_size: int = 64
    lr: float = 2e-3
    width: int = 64                 # PointNet channels: width, 2 width, 4 width
    num_points: int = 256
    crop_margin: float = 0.25       # m around the proposal's footprint
    # m above the proposal's top beyond which points are left out of its crop; null = none (the
    # default study). Why: overhead structure inside the footprint (an operating-room lamp, ~half
    # the people of the mvor rig) otherwise reads as a taller person (docs/detection.md, Across rigs)
    crop_top: float | None = None
    # leave out of a proposal's crop the points nearer (bird's-eye) another detection's centre (in
    # training: another person's); false = keep them (the default study). Why: a neighbour within
    # ~1 m pulls the box towards itself and widens it (docs/detection.md, Across rigs)
    split_neighbours: bool = False
    min_points: int = 5             # fewer points: the box is kept as it is
    refine_height: bool = True      # z and h from the network (false: the point-based ones)
    passes: int = 2                 # inference: each pass refines the previous one's boxes
    views: int = 2                  # inference: 2 = also read each box turned by 180 deg, average
    # training proposals: ground truth perturbed like the detector's errors (docs/detection.md)
    center_sigma: float = 0.06      # m
    yaw_sigma: float = 0.3          # rad
    yaw_uniform: float = 0.2        # fraction of proposals with a uniform yaw error in +-90 deg
    size_sigma: float = 0.12        # log-normal sigma on l and w
    point_dropout: float = 0.4      # max fraction of a person's points dropped

    def validate(self) -> "RefinerConfig":
        for name in ("epochs", "batch_size", "width", "num_points", "min_points", "passes"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"detect.refiner.{name}: must be >= 1, got {getattr(self, name)}")
        for name in ("lr", "crop_margin"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"detect.refiner.{name}: must be > 0, got {getattr(self, name)}")
        if self.crop_top is not None and not self.crop_top >= 0:
            raise ConfigError(f"detect.refiner.crop_top: must be >= 0 m or null, got {self.crop_top}")
        for name in ("center_sigma", "yaw_sigma", "size_sigma"):
            if getattr(self, name) < 0:
                raise ConfigError(f"detect.refiner.{name}: must be >= 0, got {getattr(self, name)}")
        for name in ("yaw_uniform", "point_dropout"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ConfigError(f"detect.refiner.{name}: must be in [0, 1), got {getattr(self, name)}")
        if self.views not in (1, 2):
            raise ConfigError(f"detect.refiner.views: must be 1 or 2, got {self.views}")
        return self


@dataclass
class BackgroundConfig:
    """Static-background model (pipeline.detect.background); composed under detect.background.

    A fixed rig sees the same walls and props in every frame: a voxel occupied in at least
    `min_fraction` of the last `window` frames of the sequence is background, and the points of
    the current frame in such voxels are removed before detection (causal: frame i uses frames
    < i only; nothing is removed before `min_frames` frames of history, so one frame is unchanged)."""
    enabled: bool = True            # on: the default study's basketball and panoptic test splits
                                    # score the same, cross-rig MOTA rises (docs/detection.md)
    voxel_size: float = 0.2         # m, side of the occupancy voxels (x, y, height above ground)
    window: int = 20                # frames of history kept
    min_frames: int = 3             # history needed before any point is removed
    min_fraction: float = 0.5       # of the history frames a voxel must be occupied in
    floor_margin: float = 0.2       # m; points lower than this above the ground are never removed
                                    # (both detectors fit the floor; PointPillars counts it per cell)
    min_extent: float = 2.0         # m; a static structure (connected background voxels) narrower
                                    # than this in x and y is kept: it may be a person standing
                                    # still (0 = remove every background voxel)
    grow: int = 1                   # voxels a removed structure is grown by: its sparsely seen
                                    # fringe would otherwise be left as person-sized fragments

    def validate(self) -> "BackgroundConfig":
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"detect.background.enabled: must be true or false, got {self.enabled!r}")
        for name, kind in (("voxel_size", float), ("window", int), ("min_frames", int),
                           ("min_fraction", float), ("floor_margin", float), ("min_extent", float),
                           ("grow", int)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                    kind is int and not float(value).is_integer()):
                raise ConfigError(f"detect.background.{name}: must be a{'n integer' if kind is int else ' number'}, "
                                  f"got {value!r}")
        if not 0.05 <= self.voxel_size <= 2.0:
            raise ConfigError(f"detect.background.voxel_size: must be in [0.05, 2.0] m, got {self.voxel_size}")
        if self.window < 1:
            raise ConfigError(f"detect.background.window: must be >= 1, got {self.window}")
        if not 1 <= self.min_frames <= self.window:
            raise ConfigError(f"detect.background.min_frames: must be in [1, window={self.window}], "
                              f"got {self.min_frames}")
        if not 0.0 < self.min_fraction <= 1.0:
            raise ConfigError(f"detect.background.min_fraction: must be in (0, 1], got {self.min_fraction}")
        if self.floor_margin < 0:
            raise ConfigError(f"detect.background.floor_margin: must be >= 0, got {self.floor_margin}")
        if not 0 <= self.grow <= 5:
            raise ConfigError(f"detect.background.grow: must be in [0, 5] voxels, got {self.grow}")
        if self.min_extent < 0:
            raise ConfigError(f"detect.background.min_extent: must be >= 0, got {self.min_extent}")
        return self


@dataclass
class SupportConfig:
    """Point support of each PointPillars box (pipeline.detect.support); composed under
    detect.support. A box is dropped when the sensor sees (almost) nothing inside it (a lamp above
    read as a head, the box put under it), or when its points between `leg_band` heights above the
    floor are a visible stem thinner than any person's legs and hips under a fuller, wider top (a
    monitor on a pole); a box whose band holds fewer than `leg_min_points` points (legs hidden by a
    table, a bench, another person) is not judged by its legs. An inference setting, applied to
    PointPillars' final boxes (docs/detection.md, "Across rigs")."""
    enabled: bool = True            # on: no labelled person of the study's or the rig sequences is
                                    # dropped, the study's figures are unchanged (docs/detection.md)
    min_points: int = 5             # body points inside the box (its footprint, bottom to top)
    leg_band: tuple[float, float] = (0.3, 1.0)   # m above the ground: legs and hips
    leg_min_points: int = 10        # fewer points in the band: no decision (legs hidden)
    min_leg_width: float = 0.12     # m; the band's 5-95 % extent along its main axis
    margin: float = 0.05            # m added to the box on every side for both counts

    def __post_init__(self):
        value = self.leg_band
        try:
            if isinstance(value, (str, bytes)):
                raise TypeError
            self.leg_band = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            raise ConfigError(f"detect.support.leg_band: must be a list of two numbers, got {value!r}") from None

    def validate(self) -> "SupportConfig":
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"detect.support.enabled: must be true or false, got {self.enabled!r}")
        for name, kind in (("min_points", int), ("leg_min_points", int), ("min_leg_width", float),
                           ("margin", float)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                    kind is int and not float(value).is_integer()):
                raise ConfigError(f"detect.support.{name}: must be a{'n integer' if kind is int else ' number'}, "
                                  f"got {value!r}")
        if self.min_points < 0:
            raise ConfigError(f"detect.support.min_points: must be >= 0, got {self.min_points}")
        if self.leg_min_points < 3:
            raise ConfigError(f"detect.support.leg_min_points: must be >= 3, got {self.leg_min_points}")
        if not 0.0 <= self.min_leg_width < 1.0:
            raise ConfigError(f"detect.support.min_leg_width: must be in [0, 1) m, got {self.min_leg_width}")
        if not 0.0 <= self.margin <= 0.5:
            raise ConfigError(f"detect.support.margin: must be in [0, 0.5] m, got {self.margin}")
        lo_hi = self.leg_band
        if len(lo_hi) != 2 or not 0.0 <= lo_hi[0] < lo_hi[1] <= 2.5:
            raise ConfigError(f"detect.support.leg_band: must be [low, high] m with 0 <= low < high <= 2.5, "
                              f"got {list(lo_hi)}")
        return self


@dataclass
class DetectorConfig:
    """PointPillars (centre-based head) for the person class, its training and post-processing.

    The BEV range is in world x/y; z limits are heights relative to the estimated ground plane,
    so the detector works whether the floor is at z = 0 (simulator) or elsewhere (real rigs)."""
    method: str = "pointpillars"        # default method of `detect()` and the CLI
    # --- input range and pillars ---
    x_range: tuple[float, float] = (-18.0, 18.0)
    y_range: tuple[float, float] = (-9.6, 9.6)
    z_range: tuple[float, float] = (-0.3, 2.7)   # relative to the ground plane
    pillar_size: float = 0.16
    ground_cut: float = 0.15            # m; lower points only feed the per-cell floor count
    use_intensity: bool = False         # simulated and real intensities differ
    # point-density inputs: "count" = log point counts per pillar and per floor cell (they carry the
    # training sensor's density); "relative" = each count over its local maximum (5 x 5 pillars,
    # floor 9 x 9 cells), so a sparser or denser LiDAR gives the same inputs (docs/detection.md)
    density_features: str = "count"
    ground_ransac_iters: int = 64
    ground_ransac_threshold: float = 0.05
    # --- network ---
    pfn_channels: int = 32
    backbone_channels: tuple[int, int] = (32, 64)
    head_channels: int = 32
    # --- decoding ---
    score_threshold: float = 0.3
    nms_iou: float = 0.1                # BEV IoU above which the lower-scored box is suppressed
    max_detections: int = 64
    refine_boxes: bool = True           # point-based refinement of centre, l/w and height
    refine_margin: float = 0.06         # m added to the refined l and w (chosen on the train split)
    # --- training ---
    seed: int = 0
    epochs: int = 60
    batch_size: int = 4
    lr: float = 2e-3
    weight_decay: float = 1e-4
    heatmap_sigma: float = 1.0          # output cells
    num_threads: int = 2                # torch threads during training (pinned: results differ between
                                        # thread counts); 0 leaves the caller's
    # --- augmentation ---
    aug_rotation: float = 3.14159265    # max |angle| (rad) of the global rotation about z
    aug_flip: bool = True
    aug_scale: tuple[float, float] = (0.95, 1.05)
    aug_point_dropout: float = 0.1      # max fraction of points dropped
    aug_copy_paste: int = 4             # people pasted per frame from a bank of training crops
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    refiner: RefinerConfig = field(default_factory=RefinerConfig)   # second stage (PointPillars)
    background: BackgroundConfig = field(default_factory=BackgroundConfig)   # sequences only
    support: SupportConfig = field(default_factory=SupportConfig)   # PointPillars boxes' point support

    def __post_init__(self):
        if isinstance(self.cluster, dict):
            self.cluster = ClusterConfig(**self.cluster)
        if isinstance(self.refiner, dict):
            self.refiner = RefinerConfig(**self.refiner)
        if isinstance(self.background, dict):
            self.background = BackgroundConfig(**self.background)
        if isinstance(self.support, dict):
            self.support = SupportConfig(**self.support)
        for name in ("x_range", "y_range", "z_range", "aug_scale", "backbone_channels"):
            value = getattr(self, name)
            kind = int if name == "backbone_channels" else float
            try:
                if isinstance(value, (str, bytes)):
                    raise TypeError
                setattr(self, name, tuple(kind(v) for v in value))
            except (TypeError, ValueError):
                raise ConfigError(f"detect.{name}: must be a list of two numbers, got {value!r}") from None

    @property
    def output_stride(self) -> int:
        return 2

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(nx, ny) pillars; both rounded up to a multiple of 4 so the backbone strides divide."""
        import math
        # (the 1e-6 keeps a range that is a whole number of pillars from rounding up by float error)
        nx = math.ceil((self.x_range[1] - self.x_range[0]) / self.pillar_size / 4 - 1e-6) * 4
        ny = math.ceil((self.y_range[1] - self.y_range[0]) / self.pillar_size / 4 - 1e-6) * 4
        return nx, ny

    def validate(self) -> "DetectorConfig":
        if self.method not in METHODS:
            raise ConfigError(f"detect.method: must be one of {METHODS}, got {self.method!r}")
        for name in ("x_range", "y_range", "z_range", "aug_scale"):
            lo_hi = getattr(self, name)
            if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1]:
                raise ConfigError(f"detect.{name}: must be [low, high] with low < high, got {lo_hi}")
        if self.density_features not in DENSITY_FEATURES:
            raise ConfigError(f"detect.density_features: must be one of {DENSITY_FEATURES}, "
                              f"got {self.density_features!r}")
        if not 0.02 <= self.pillar_size <= 1.0:
            raise ConfigError(f"detect.pillar_size: must be in [0.02, 1.0] m, got {self.pillar_size}")
        if not self.z_range[0] <= self.ground_cut < self.z_range[1]:
            raise ConfigError(f"detect.ground_cut: must lie within z_range {self.z_range}, got {self.ground_cut}")
        nx, ny = self.grid_shape
        if nx * ny > 4_000_000:
            raise ConfigError(f"detect.x_range/y_range: {nx}x{ny} pillars is too large a grid")
        for name in ("pfn_channels", "head_channels", "epochs", "batch_size", "max_detections",
                     "ground_ransac_iters"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"detect.{name}: must be >= 1, got {getattr(self, name)}")
        if len(self.backbone_channels) != 2 or min(self.backbone_channels) < 1:
            raise ConfigError(f"detect.backbone_channels: two positive ints, got {self.backbone_channels}")
        if not 0.0 <= self.score_threshold < 1.0:
            raise ConfigError(f"detect.score_threshold: must be in [0, 1), got {self.score_threshold}")
        if not 0.0 <= self.nms_iou <= 1.0:
            raise ConfigError(f"detect.nms_iou: must be in [0, 1], got {self.nms_iou}")
        if not self.lr > 0:
            raise ConfigError(f"detect.lr: must be > 0, got {self.lr}")
        if not 0.0 <= self.aug_point_dropout < 1.0:
            raise ConfigError(f"detect.aug_point_dropout: must be in [0, 1), got {self.aug_point_dropout}")
        if self.aug_copy_paste < 0:
            raise ConfigError(f"detect.aug_copy_paste: must be >= 0, got {self.aug_copy_paste}")
        if self.refine_margin < 0:
            raise ConfigError(f"detect.refine_margin: must be >= 0, got {self.refine_margin}")
        if self.heatmap_sigma <= 0:
            raise ConfigError(f"detect.heatmap_sigma: must be > 0, got {self.heatmap_sigma}")
        self.cluster.validate()
        self.refiner.validate()
        self.background.validate()
        self.support.validate()
        return self

    def to_dict(self) -> dict[str, Any]:
        def plain(value):          # tuples as lists, nested sections too (YAML, checkpoints)
            if isinstance(value, dict):
                return {k: plain(v) for k, v in value.items()}
            return list(value) if isinstance(value, tuple) else value
        return plain(asdict(self))

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> "DetectorConfig":
        """Build from a mapping (e.g. the `detect` section of params.yaml) with the project's typed
        loader (sim.typed_config): unknown keys, types, the nested sections and every validate()
        are checked, each problem one ConfigError naming the key."""
        return build_dataclass(cls, values, "detect")
