"""Static-background model for a fixed rig: points that stay put over a sequence are removed
before detection (background subtraction, as for cameras, on LiDAR occupancy).

A rig that does not move sees the same walls, benches and equipment in every frame, and a
detector trained on one rig may take them for people on another. `BackgroundModel` keeps, for the
last `window` frames of the sequence, which voxels (side `voxel_size`, over the detector's x/y
range and height above the ground) held at least one point; a voxel occupied in at least
`min_fraction` of those frames is background. People move, so the voxels they pass through are
occupied for a few frames only.

Causal and online: frame i is filtered with the occupancy of frames < i (then added to it), so
the same code runs on a live stream. Until `min_frames` frames are known nothing is removed: a
single real frame goes to the detector unchanged. Points lower than `floor_margin` above the
ground are always kept (the floor is static too, but both detectors fit the ground plane to it and
PointPillars counts floor points per cell). Deterministic: no randomness besides the seeded ground
fit the detectors already use.

Every place that runs a detector over a sequence wraps it once per sequence:

    detector = sequence_detector(detector)          # detector.cfg.background decides; or pass one
    for frame in sequence:                           # consecutive frames, in time order
        det = detector(points, intensity)

`sequence_detector` returns the detector itself when the model is off (`detect.background.enabled:
false`), so the wrapper costs nothing then."""
from __future__ import annotations

from collections import deque

import numpy as np

from .config import BackgroundConfig, DetectorConfig
from .ground import GroundPlane, estimate_ground, sanitize_points


class BackgroundModel:
    """Occupancy of the last `cfg.window` frames on a dense voxel grid over `x_range` x `y_range`
    x heights from `cfg.floor_margin` to the top of `z_range` above the ground; points outside the
    grid are never background."""

    def __init__(self, cfg: BackgroundConfig, x_range, y_range, z_range):
        self.cfg = cfg.validate()
        # heights from floor_margin up: the floor is static too, but in the grid it would join
        # every person standing on it to one structure
        z0 = max(z_range[0], cfg.floor_margin)
        self.origin = np.array([x_range[0], y_range[0], z0], np.float64)
        extent = np.array([x_range[1] - x_range[0], y_range[1] - y_range[0], max(z_range[1] - z0, cfg.voxel_size)])
        self.shape = np.maximum(np.ceil(extent / cfg.voxel_size - 1e-6), 1).astype(np.int64)
        self.counts = np.zeros(int(np.prod(self.shape)), np.uint16)   # window <= 65535 frames
        self.history: deque[np.ndarray] = deque()     # occupied voxel ids of each remembered frame

    def reset(self) -> None:
        self.counts[:] = 0
        self.history.clear()

    def voxel_ids(self, xyz: np.ndarray, height: np.ndarray) -> np.ndarray:
        """Flat voxel id per point, -1 outside the grid."""
        coords = np.c_[xyz[:, :2], height].astype(np.float64)
        cell = np.floor((coords - self.origin) / self.cfg.voxel_size).astype(np.int64)
        inside = ((cell >= 0) & (cell < self.shape)).all(axis=1)
        ids = (cell[:, 0] * self.shape[1] + cell[:, 1]) * self.shape[2] + cell[:, 2]
        return np.where(inside, ids, -1)

    def background(self, ids: np.ndarray) -> np.ndarray:
        """Mask of the points (by voxel id) that lie in background voxels of the history: voxels
        occupied in >= min_fraction of the remembered frames, in a connected static structure at
        least `min_extent` wide (a smaller static blob may be a person standing still)."""
        frames = len(self.history)
        if frames < self.cfg.min_frames:
            return np.zeros(len(ids), bool)
        need = max(1, int(np.ceil(self.cfg.min_fraction * frames - 1e-9)))
        static = self.counts >= need
        if self.cfg.min_extent > 0 and static.any():
            static = self._large_structures(static)
        inside = ids >= 0
        out = np.zeros(len(ids), bool)
        out[inside] = static[ids[inside]]
        return out

    def _large_structures(self, static: np.ndarray) -> np.ndarray:
        """The static voxels whose 26-connected component spans >= min_extent in x or y."""
        from scipy import ndimage

        grid = static.reshape(self.shape)
        labels, count = ndimage.label(grid, structure=np.ones((3, 3, 3), bool))
        cells = self.cfg.min_extent / self.cfg.voxel_size
        large = np.zeros(count + 1, bool)
        for k, box in enumerate(ndimage.find_objects(labels), start=1):
            large[k] = max(box[0].stop - box[0].start, box[1].stop - box[1].start) >= cells - 1e-6
        structures = large[labels]
        if self.cfg.grow > 0 and structures.any():
            # the structure's fringe, seen in too few frames to count as static (a sparse scan
            # pattern far away), would be left as person-sized fragments: removed with it
            structures = ndimage.binary_dilation(structures, structure=np.ones((3, 3, 3), bool),
                                                 iterations=self.cfg.grow)
        return structures.reshape(-1)

    def add(self, ids: np.ndarray) -> None:
        """Remember one frame's occupied voxels (forgetting the oldest beyond the window)."""
        occupied = np.zeros(len(self.counts), bool)
        occupied[ids[ids >= 0]] = True
        frame = np.flatnonzero(occupied)
        self.counts[frame] += 1
        self.history.append(frame)
        if len(self.history) > self.cfg.window:
            self.counts[self.history.popleft()] -= 1

    def step(self, xyz: np.ndarray, height: np.ndarray) -> np.ndarray:
        """Background mask of this frame's points from the earlier frames, then remember it."""
        ids = self.voxel_ids(xyz, height)
        mask = self.background(ids)
        self.add(ids)
        return mask


class SequenceDetector:
    """A detector applied to the consecutive frames of one sequence with the static background
    removed first. Same call signature as the detectors; `cfg` is the wrapped detector's (range,
    ground fit), `background` the model's settings; `last_removed` counts the last frame's removed
    points. One instance per sequence (or `reset()` between sequences)."""

    def __init__(self, detector, background: BackgroundConfig | None = None):
        self.detector = detector
        self.cfg: DetectorConfig = detector.cfg
        self.background = (background or self.cfg.background).validate()
        self.model = BackgroundModel(self.background, self.cfg.x_range, self.cfg.y_range, self.cfg.z_range)
        self.last_removed = 0

    def reset(self) -> None:
        self.model.reset()
        self.last_removed = 0

    def ground(self, xyz: np.ndarray) -> GroundPlane:
        """The plane the detectors would fit themselves (same crop, RANSAC settings and seed), so
        a frame with nothing removed gives exactly the plain detector's result."""
        (x0, x1), (y0, y1) = self.cfg.x_range, self.cfg.y_range
        in_xy = (xyz[:, 0] >= x0) & (xyz[:, 0] < x1) & (xyz[:, 1] >= y0) & (xyz[:, 1] < y1)
        return estimate_ground(xyz[in_xy], iterations=self.cfg.ground_ransac_iters,
                               threshold=self.cfg.ground_ransac_threshold, seed=self.cfg.seed)

    def __call__(self, points, intensity=None):
        xyz, inten = sanitize_points(points, intensity)
        ground = self.ground(xyz)
        height = ground.height(xyz)
        remove = self.model.step(xyz, height)
        self.last_removed = int(remove.sum())
        if self.last_removed:
            keep = ~remove
            xyz, inten = xyz[keep], None if inten is None else inten[keep]
        return self.detector(xyz, inten, ground=ground)


def sequence_detector(detector, background: BackgroundConfig | None = None):
    """`detector` with the static-background model of `background` (default: the detector's own
    `cfg.background`, i.e. the `detect.background` section it was built or trained with) for one
    new sequence; the detector itself when the model is off or the detector has no settings (a
    test's stand-in)."""
    if isinstance(detector, SequenceDetector):      # a new sequence: a fresh model, never two
        background = background or detector.background
        detector = detector.detector
    if background is None:
        background = getattr(getattr(detector, "cfg", None), "background", None)
    if background is None or not background.validate().enabled:
        return detector
    return SequenceDetector(detector, background)
