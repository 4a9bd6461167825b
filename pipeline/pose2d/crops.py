"""Top-down crop geometry: a person's 3D extent -> its 2D box in a view -> square crops, and the
mask that keeps a crowded crop on its own person.

Pixels follow the project's convention (sim.geometry): origin top-left, pixel centres at integers.
A `Crop` is a square of side `size` image pixels centred at `center`, turned by `rotation`
radians (MediaPipe's convention: positive turns the crop's up axis towards image +x). Crop
coordinates are normalised to [0, 1] across the square, so pixel i of an S-pixel crop has its
centre at (i + 0.5) / S, which is how BlazePose's landmark outputs (crop pixels / S) read.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import Camera, rotation_z


@dataclass(frozen=True)
class Crop:
    center: tuple[float, float]
    size: float
    rotation: float = 0.0

    def _rot(self) -> np.ndarray:
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        return np.array([[c, -s], [s, c]])

    def to_image(self, n) -> np.ndarray:
        """Normalised crop coordinates (..., 2) -> image pixels (..., 2)."""
        d = (np.asarray(n, dtype=np.float64) - 0.5) * self.size
        return d @ self._rot().T + np.asarray(self.center, dtype=np.float64)

    def from_image(self, uv) -> np.ndarray:
        """Image pixels (..., 2) -> normalised crop coordinates (..., 2)."""
        d = np.asarray(uv, dtype=np.float64) - np.asarray(self.center, dtype=np.float64)
        return d @ self._rot() / self.size + 0.5

    def pixel_grid(self, n: int) -> np.ndarray:
        """Image coordinates of the centres of an n x n pixel grid over the crop, (n, n, 2) [row, col]."""
        c = (np.arange(n) + 0.5) / n
        xx, yy = np.meshgrid(c, c)
        return self.to_image(np.stack([xx, yy], axis=-1))


def crop_from_box(lo, hi, scale: float = 1.25) -> Crop:
    """Square upright crop around a 2D box (lo, hi corners): its centre, side scale x longest edge."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    return Crop(center=tuple((lo + hi) / 2), size=float(scale * max(hi - lo)))


def crop_from_alignment(hip, top, scale: float = 1.25) -> Crop:
    """BlazePose's own re-crop from its landmarks 33 (hip centre) and 34 (a point whose distance to
    the hip centre is the body's radius): centre at the hip, side 2 x radius x scale, turned so that
    hip -> top points up in the crop."""
    hip, top = np.asarray(hip, dtype=np.float64), np.asarray(top, dtype=np.float64)
    d = top - hip
    rotation = np.pi / 2 - np.arctan2(-d[1], d[0])
    rotation = (rotation + np.pi) % (2 * np.pi) - np.pi
    return Crop(center=tuple(hip), size=float(2 * np.linalg.norm(d) * scale), rotation=float(rotation))


def box_corners(box) -> np.ndarray:
    """The 8 corners (8, 3) of a yawed 3D box (cx, cy, cz, l, w, h, yaw)."""
    cx, cy, cz, length, width, height, yaw = (float(v) for v in np.asarray(box)[:7])
    sx, sy, sz = np.meshgrid([-0.5, 0.5], [-0.5, 0.5], [-0.5, 0.5], indexing="ij")
    local = np.stack([sx.ravel() * length, sy.ravel() * width, sz.ravel() * height], axis=1)
    return local @ rotation_z(yaw).T + np.array([cx, cy, cz])


def extent_box(points) -> np.ndarray:
    """Axis-aligned 3D box (cx, cy, cz, l, w, h, 0) of a person's points (N >= 1, 3)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = p.min(0), p.max(0)
    return np.concatenate([(lo + hi) / 2, hi - lo, [0.0]])


def box_in_view(cam: Camera, box, min_visible: float = 0.5):
    """The 2D box (lo, hi) of a 3D box's projection, or None when the box is behind the camera or
    less than `min_visible` of its projected area lies inside the image."""
    uv, depth = cam.project(box_corners(box))
    if not np.isfinite(uv).all() or (depth <= 0).any():
        return None
    lo, hi = uv.min(0), uv.max(0)
    area = float(np.prod(hi - lo))
    ilo = np.maximum(lo, -0.5)
    ihi = np.minimum(hi, [cam.width - 0.5, cam.height - 0.5])
    inside = float(np.prod(np.clip(ihi - ilo, 0, None)))
    if area <= 0 or inside < min_visible * area:
        return None
    return lo, hi


def project_in_front(cam: Camera, points) -> np.ndarray:
    """Pixels (n, 2) of the points in front of the camera (the others dropped)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros((0, 2))
    uv, depth = cam.project(pts)
    ok = np.isfinite(uv).all(1) & (depth > 0)
    return uv[ok]


class PersonMask:
    """Which pixels of a crop belong to the target rather than to a neighbour.

    A pixel is masked (painted over before the estimator sees it) when it lies within `margin`
    pixels of a neighbour's projected LiDAR points, nearer to them than to the target's, and more
    than `margin` from every target point: the neighbour's silhouette, less what could be the
    target's (optionally only inside `region`, e.g. the target's 2D box; on the real frame that
    variant measured worse: 4.8 vs 4.1 px). Background far from every person is kept, and so
    are limbs the LiDAR missed unless a neighbour's body is there. Why: BlazePose, given a crowded crop,
    jumps to the most prominent body, which need not be the one the crop was made for."""

    def __init__(self, target_uv, other_uv, margin: float, region=None):
        from scipy.spatial import cKDTree

        self.margin = float(margin)
        self.region = None if region is None else (np.asarray(region[0], float), np.asarray(region[1], float))
        self.target = cKDTree(np.asarray(target_uv).reshape(-1, 2)) if len(target_uv) else None
        self.other = cKDTree(np.asarray(other_uv).reshape(-1, 2)) if len(other_uv) else None

    @property
    def active(self) -> bool:
        return self.target is not None and self.other is not None

    def keep(self, uv) -> np.ndarray:
        """Boolean mask over pixels uv (..., 2): True where the pixel is kept."""
        shape = uv.shape[:-1]
        if not self.active:
            return np.ones(shape, dtype=bool)
        q = uv.reshape(-1, 2)
        d_t, _ = self.target.query(q)
        d_o, _ = self.other.query(q)
        neighbour = (d_o <= self.margin) & (d_o < d_t) & (d_t > self.margin)
        if self.region is not None:
            neighbour &= ((q >= self.region[0]) & (q <= self.region[1])).all(1)
        return ~neighbour.reshape(shape)


def sample_crop(image, crop: Crop, size: int, keep_fn=None, mask_grid: int = 64) -> np.ndarray:
    """Bilinear sample of an RGB image (PIL image, or (H, W, 3) uint8 array) over the crop ->
    (size, size, 3) float32 in [0, 1]. Outside the image: black. Pixels that `keep_fn(uv)` rejects
    (evaluated on a coarse mask_grid^2 grid, then upsampled) are painted with the mean colour of
    the kept ones."""
    from PIL import Image

    if not isinstance(image, Image.Image):
        image = Image.fromarray(np.asarray(image, dtype=np.uint8))
    # PIL's affine map reads continuous coordinates with pixel centres at i + 0.5 on both sides;
    # ours are at integers, hence the 0.5 shifts. Output pixel centre (x + 0.5) / size = n.
    A = crop._rot() * (crop.size / size)
    off = np.asarray(crop.center, dtype=np.float64) + 0.5 - crop._rot() @ np.array([crop.size / 2, crop.size / 2])
    out = image.transform((size, size), Image.Transform.AFFINE,
                          (A[0, 0], A[0, 1], off[0], A[1, 0], A[1, 1], off[1]), resample=Image.Resampling.BILINEAR)
    out = np.asarray(out, dtype=np.float32) / 255.0
    if keep_fn is not None:
        step = size // mask_grid
        keep = keep_fn(crop.pixel_grid(mask_grid))
        if not keep.all():
            keep = np.repeat(np.repeat(keep, step, axis=0), step, axis=1)
            fill = out[keep].mean(0) if keep.any() else np.full(3, 0.5, dtype=np.float32)
            out = out.copy()
            out[~keep] = fill
    return out
