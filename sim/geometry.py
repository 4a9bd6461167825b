"""The project's one implementation of camera and rigid-body geometry.

Every component (simulator labels, renderer set-up, the pose network's back-projection, the DLT
baseline, the 2D losses) projects through the functions here, so a convention change happens once.

Conventions (see docs/conventions): world frame right-handed, z up, metres. Cameras are OpenCV
pinhole: x right, y down, z forward; extrinsics map world -> camera (X_cam = R X_world + t);
distortion is OpenCV's (k1, k2, p1, p2, k3); pixel centres at integer coordinates, origin top-left.

The projection functions are written with operators shared by NumPy arrays and torch tensors, so the
same code runs inside the network (differentiably, on GPU) and in the simulator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _like(value, ref):
    """Convert `value` to the array type (NumPy or torch) and dtype/device of `ref`."""
    if type(ref).__module__.startswith("torch"):
        import torch

        return torch.as_tensor(np.asarray(value) if not isinstance(value, torch.Tensor) else value,
                               dtype=ref.dtype, device=ref.device)
    return np.asarray(value, dtype=ref.dtype if np.issubdtype(ref.dtype, np.floating) else np.float64)


def _is_torch(x) -> bool:
    return type(x).__module__.startswith("torch")


def _distort_xy(x, y, dist, r2=None):
    """The OpenCV radial-tangential model on normalised coordinates x, y (any matching shapes);
    dist (..., 5) whose leading dims broadcast against x's leading dims (trailing axis of x is
    the point axis); r2 = x^2 + y^2 when the caller has it already."""
    k1, k2, p1, p2, k3 = (dist[..., i, None] for i in range(5))
    # Horner form and shared products: the same polynomial in fewer passes over the points (this
    # runs on every node of every cube in every view during training)
    x2, y2, xy = x * x, y * y, x * y
    if r2 is None:
        r2 = x2 + y2
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + (2 * p1) * xy + p2 * (r2 + 2 * x2)
    yd = y * radial + p1 * (r2 + 2 * y2) + (2 * p2) * xy
    return xd, yd


def _stack2(a, b):
    if _is_torch(a):
        import torch

        return torch.stack([a, b], dim=-1)
    return np.stack([a, b], axis=-1)


def distort_normalized(xy, dist):
    """Apply OpenCV radial-tangential distortion to normalised image coordinates (..., 2)."""
    d = _like(dist, xy).reshape(-1)[:5]
    xd, yd = _distort_xy(xy[..., 0], xy[..., 1], d)
    return _stack2(xd, yd)


def undistort_normalized(xy_d: np.ndarray, dist: np.ndarray, iterations: int = 20) -> np.ndarray:
    """Invert `distort_normalized` by fixed-point iteration (as OpenCV's undistortPoints does),
    then by Newton's method for the points where that did not converge (strong lenses towards
    their corners); NaN for a point that no undistorted point maps to (beyond a lens fold).
    xy_d (..., N, 2); dist (5,), or (..., 5) with one set of coefficients per leading index (all
    the views of a person at once: xy_d (V, N, 2), dist (V, 5))."""
    xy_d = np.asarray(xy_d, dtype=np.float64)
    dist = np.asarray(dist, dtype=np.float64)
    if not np.any(dist):
        return xy_d.copy()
    d = dist.reshape(-1)[:5] if dist.ndim <= 1 else dist
    x0, y0 = xy_d[..., 0], xy_d[..., 1]
    x, y = x0, y0
    with np.errstate(all="ignore"):           # a diverging point overflows; it is solved below
        for _ in range(iterations):
            xd, yd = _distort_xy(x, y, d)
            x, y = x - (xd - x0), y - (yd - y0)
    # The fixed-point iteration converges where the lens is gentle (every point of the study's
    # rigs), but stalls or diverges towards the corners of strong lenses: the heterogeneous preset's
    # wide angle (k1 -0.28) was 138 px off at its corners after 20 iterations, a pincushion lens
    # (k1, k2 > 0) diverges. Those points, and only those, are solved again by Newton's method;
    # a point the lens model maps nothing to (beyond the fold of a strong barrel) becomes NaN
    # rather than a wrong ray.
    with np.errstate(all="ignore"):
        xd, yd = _distort_xy(x, y, d)
        bad = ~((np.abs(xd - x0) <= UNDISTORT_TOL) & (np.abs(yd - y0) <= UNDISTORT_TOL))
        bad &= np.isfinite(x0) & np.isfinite(y0)
        if bad.any():
            x, y = np.array(x, copy=True), np.array(y, copy=True)
            dd = np.broadcast_to(d[..., None, :], x.shape + (5,))[bad]          # (M, 5)
            xs, ys = _undistort_newton(x0[bad][:, None], y0[bad][:, None], dd)
            x[bad], y[bad] = xs[:, 0], ys[:, 0]
    return np.stack([x, y], axis=-1)


def radial_slope(dist, r2):
    """d r_d / d r of the radial lens model r_d = r (1 + k1 r^2 + k2 r^4 + k3 r^6) at undistorted
    squared radii r2 (array): where it is not positive the model has folded back."""
    k1, k2, _, _, k3 = (float(v) for v in np.asarray(dist, np.float64).reshape(-1)[:5])
    return 1 + 3 * k1 * r2 + 5 * k2 * r2 * r2 + 7 * k3 * r2 ** 3


def lens_fold_r2(dist):
    """Per camera (dist (..., 5), NumPy or torch): the undistorted squared normalised radius s at
    which the radial lens model first stops increasing, i.e. the smallest positive root of its
    slope p(s) = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3 (radial_slope in s = r^2); inf where p has none.
    Computed as the largest positive real root u = 1 / s of the monic u^3 + 3 k1 u^2 + 5 k2 u + 7 k3
    (an eigenvalue of its companion matrix: one batched call, and no special case for k3 = 0)."""
    if _is_torch(dist):
        import torch

        xp, d = torch, dist.detach().to(torch.float64)       # on its device: no synchronisation
    else:
        xp, d = np, np.asarray(dist, np.float64)
    k1, k2, k3 = d[..., 0], d[..., 1], d[..., 4]
    one, zero = xp.ones_like(k1), xp.zeros_like(k1)
    companion = xp.stack([xp.stack([-3 * k1, -5 * k2, -7 * k3], -1),
                          xp.stack([one, zero, zero], -1),
                          xp.stack([zero, one, zero], -1)], -2)
    u = xp.linalg.eigvals(companion)
    real = xp.abs(u.imag) <= 1e-9 * xp.maximum(xp.ones_like(u.real), xp.abs(u.real))
    u_max = xp.amax(xp.where(real & (u.real > 0), u.real, xp.zeros_like(u.real)), -1)
    s = xp.where(u_max > 0, 1.0 / xp.where(u_max > 0, u_max, xp.ones_like(u_max)),
                 xp.full_like(u_max, math.inf))
    return s.to(dist.dtype) if xp is not np else s


def on_lens_branch(r2, dist):
    """Whether points at undistorted squared normalised radii r2 (..., N) lie on the radial lens
    model's first, increasing stretch (before lens_fold_r2): the only points a real lens images
    there. Beyond its fold the polynomial maps a point further off-axis back towards the centre,
    so projecting it would put it at a wrong pixel, possibly inside the image. dist (..., 5) whose
    leading dims broadcast against r2's; NumPy or torch (no gradient)."""
    return r2 < lens_fold_r2(dist)[..., None]


def lens_fold_radius(dist) -> float:
    """The undistorted normalised radius at which the radial lens model stops increasing
    (sqrt of lens_fold_r2; inf when it never does, up to r = 10, i.e. 84 deg off-axis): beyond it
    the model folds back, so undistortion has no answer there and a point further off-axis
    projects, by the polynomial, towards the centre again."""
    s = float(lens_fold_r2(np.asarray(dist, np.float64).reshape(-1)[:5]))
    return math.sqrt(s) if s <= 100.0 else math.inf


UNDISTORT_TOL = 1e-10      # normalised image units (1e-7 px at a 1000 px focal length)


def _undistort_newton(x0, y0, d, iterations: int = 60):
    """Solve distort(x, y) = (x0, y0) for points x0, y0 (M, 1) with their coefficients d (M, 5)
    (_distort_xy's layout: one point per row) by damped Newton steps from the distorted point;
    NaN where no solution is found."""
    k1, k2, p1, p2, k3 = (d[:, i, None] for i in range(5))
    x, y = x0.copy(), y0.copy()

    def residual(x, y):
        xd, yd = _distort_xy(x, y, d)
        return xd - x0, yd - y0

    def jacobian(x, y):
        """d(xd, yd) / d(x, y) of _distort_xy: (d xd/dx, d xd/dy = d yd/dx, d yd/dy)."""
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2 * k2 + 3 * k3 * r2)                 # d radial / d r2
        return (radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x,
                2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y,
                radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x)

    ex, ey = residual(x, y)
    for _ in range(iterations):
        # a point stops where it has converged, so its result does not depend on the others
        active = ~((np.abs(ex) <= UNDISTORT_TOL) & (np.abs(ey) <= UNDISTORT_TOL))
        if not active.any():
            break
        a, b, c = jacobian(x, y)
        det = a * c - b * b
        sx, sy = (c * ex - b * ey) / det, (a * ey - b * ex) / det
        step = np.where(active, 1.0, 0.0)
        for _ in range(8):                        # halve a step that does not reduce the residual
            nx, ny = x - step * sx, y - step * sy
            fx, fy = residual(nx, ny)
            worse = active & ~(np.hypot(fx, fy) < np.hypot(ex, ey))
            if not worse.any():
                break
            step = np.where(worse, step / 2, step)
        keep = active & np.isfinite(nx) & np.isfinite(ny)
        x, y = np.where(keep, nx, x), np.where(keep, ny, y)
        ex, ey = np.where(keep, fx, ex), np.where(keep, fy, ey)
    ok = (np.abs(ex) <= UNDISTORT_TOL) & (np.abs(ey) <= UNDISTORT_TOL)
    # the lens's own branch only: a root on the far side of the centre, or where the model has
    # folded back (Jacobian not positive), solves the polynomial but is not where the ray came from
    a, b, c = jacobian(x, y)
    ok &= (x * x0 + y * y0 > 0) & (a * c - b * b > 0)
    return np.where(ok, x, np.nan), np.where(ok, y, np.nan)


def project_batched(X, K, R, t, dist=None, min_depth: float = 1e-6):
    """The project's one projection formula, batched over cameras (NumPy or torch, differentiable).

    X (..., N, 3) world points; K (..., 3, 3), R (..., 3, 3), t (..., 3) and dist (..., 5) or None
    are camera parameters whose leading dims `...` broadcast against X's leading dims: e.g. X
    (B, 1, N, 3) with K (B, V, 3, 3) projects every person's points into every view. Returns
    uv (..., N, 2) pixels and depth (..., N); points at or behind the camera (depth <= min_depth),
    or beyond the lens model's fold (on_lens_branch), get uv = NaN. Camera parameters follow X's
    type, dtype and device.
    """
    u, v, depth, safe = project_uv(X, K, R, t, dist, min_depth)
    uv = _stack2(u, v)
    if _is_torch(X):
        import torch

        uv = torch.where(safe[..., None], uv, torch.full_like(uv, float("nan")))
    else:
        uv = np.where(safe[..., None], uv, np.nan)
    return uv, depth


def project_uv(X, K, R, t, dist=None, min_depth: float = 1e-6):
    """`project_batched` without the final stacking: (u (..., N), v (..., N), depth (..., N),
    safe (..., N)). A point is safe in front of the camera (depth > min_depth) and, with a lens
    model, on its first branch (on_lens_branch: not beyond the radius where the polynomial folds
    back). u, v are finite but meaningless where not safe (callers mask them); for hot paths that
    use u and v apart."""
    K, R, t = _like(K, X), _like(R, X), _like(t, X)
    Xc = X @ R.swapaxes(-1, -2) + t[..., None, :]
    depth = Xc[..., 2]
    safe = depth > min_depth
    if _is_torch(X):
        import torch

        denom = torch.where(safe, depth, torch.ones_like(depth))
    else:
        denom = np.where(safe, depth, 1.0)
    x, y = Xc[..., 0] / denom, Xc[..., 1] / denom
    if dist is not None:
        d = _like(dist, X)
        r2 = x * x + y * y
        safe = safe & on_lens_branch(r2.detach() if _is_torch(r2) else r2, d)
        x, y = _distort_xy(x, y, d, r2)
    u = K[..., 0, 0, None] * x + K[..., 0, 1, None] * y + K[..., 0, 2, None]
    v = K[..., 1, 1, None] * y + K[..., 1, 2, None]
    return u, v, depth, safe


def project_points(X, K, R, t, dist=None, min_depth: float = 1e-6):
    """Project world points X (..., 3) through one camera to pixels: (uv (..., 2), depth (...)).

    A thin wrapper of `project_batched` (the one formula). Points at or behind the camera, or
    beyond the lens model's fold, get uv = NaN so callers cannot mistake them for image points.
    NumPy arrays and torch tensors alike.
    """
    shape = tuple(X.shape[:-1])
    flat = X.reshape(-1, 3)
    # an all-zero distortion is the identity: skipping it is exact and saves the simulator time
    if dist is not None and not np.any(np.asarray(dist if not hasattr(dist, "cpu") else dist.cpu())):
        dist = None
    uv, depth = project_batched(flat, K, R, t, dist, min_depth)
    return uv.reshape(shape + (2,)), depth.reshape(shape)


def scale_intrinsics(K, factor: float, factor_y: float | None = None):
    """K (..., 3, 3) for images resized by `factor` (NumPy or torch), or by `factor` across and
    `factor_y` down. With pixel centres at integers, a pixel u maps to (u + 0.5) * factor - 0.5."""
    fy = factor if factor_y is None else factor_y
    K = K.clone() if _is_torch(K) else np.array(K, dtype=np.float64, copy=True)
    K[..., 0, 0] *= factor
    K[..., 1, 1] *= fy
    K[..., 0, 1] *= factor
    K[..., 0, 2] = (K[..., 0, 2] + 0.5) * factor - 0.5
    K[..., 1, 2] = (K[..., 1, 2] + 0.5) * fy - 0.5
    return K


def repose_for_world_rotation(R, t, rotation, pivot):
    """Extrinsics (R', t') under which a camera sees the world rotated by `rotation` about
    `pivot` (X' = rotation (X - c) + c) exactly as (R, t) saw the original world, so image
    coordinates stay valid: R' = R rotation^T, t' = t + R c - R' c. Batched over leading dims
    (R (..., 3, 3), t (..., 3), rotation (..., 3, 3), pivot (..., 3)); NumPy or torch."""
    R2 = R @ rotation.swapaxes(-1, -2)
    t2 = t + (R @ pivot[..., None])[..., 0] - (R2 @ pivot[..., None])[..., 0]
    return R2, t2


@dataclass
class Camera:
    """A calibrated pinhole camera (OpenCV model). R, t map world -> camera."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    name: str = ""

    def __post_init__(self):
        self.K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(3)
        self.dist = np.asarray(self.dist, dtype=np.float64).reshape(-1)
        if self.dist.size < 5:
            self.dist = np.concatenate([self.dist, np.zeros(5 - self.dist.size)])
        self.width, self.height = int(self.width), int(self.height)

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def look_at(cls, eye, target, width: int, height: int, fx: float, fy: float | None = None,
                cx: float | None = None, cy: float | None = None, dist=None, name: str = "",
                up=(0.0, 0.0, 1.0)) -> "Camera":
        """A camera at `eye` looking at `target` with image 'up' towards world `up`."""
        R = look_at_rotation(eye, target, up)
        eye = np.asarray(eye, dtype=np.float64)
        K = np.array([[fx, 0.0, (width - 1) / 2 if cx is None else cx],
                      [0.0, fx if fy is None else fy, (height - 1) / 2 if cy is None else cy],
                      [0.0, 0.0, 1.0]])
        return cls(K=K, R=R, t=-R @ eye, width=width, height=height,
                   dist=np.zeros(5) if dist is None else dist, name=name)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Camera":
        return cls(K=d["K"], R=d["R"], t=d["t"], width=d["width"], height=d["height"],
                   dist=d.get("dist", np.zeros(5)), name=d.get("name", ""))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "width": self.width, "height": self.height,
                "K": self.K.tolist(), "R": self.R.tolist(), "t": self.t.tolist(),
                "dist": self.dist.tolist()}

    # --- properties -----------------------------------------------------------------------------
    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, C = -R^T t."""
        return -self.R.T @ self.t

    @property
    def extrinsic(self) -> np.ndarray:
        """4x4 world -> camera matrix."""
        return pose_matrix(self.R, self.t)

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view of the pinhole model, degrees."""
        fx, fy = self.K[0, 0], self.K[1, 1]
        return (float(np.degrees(2 * np.arctan(self.width / (2 * fx)))),
                float(np.degrees(2 * np.arctan(self.height / (2 * fy)))))

    def scaled(self, factor: float) -> "Camera":
        """The same camera with images resized by `factor` (e.g. 0.25 for heatmaps).

        With pixel centres at integers, a pixel u maps to (u + 0.5) * factor - 0.5.
        """
        K = scale_intrinsics(self.K, factor)
        return Camera(K=K, R=self.R, t=self.t, width=int(round(self.width * factor)),
                      height=int(round(self.height * factor)), dist=self.dist, name=self.name)

    def with_world_rotated(self, rotation, pivot) -> "Camera":
        """The camera that sees the world rotated by `rotation` (3x3) about `pivot` exactly as
        this one sees the original (repose_for_world_rotation), so 2D detections stay valid."""
        R2, t2 = repose_for_world_rotation(self.R, self.t, np.asarray(rotation, np.float64),
                                           np.asarray(pivot, np.float64).reshape(3))
        return Camera(K=self.K, R=R2, t=t2, width=self.width, height=self.height, dist=self.dist,
                      name=self.name)

    # --- projection -----------------------------------------------------------------------------
    def project(self, X, distort: bool = True):
        """World points (..., 3) -> (pixels (..., 2), depth (...)). NaN pixels behind the camera
        or beyond the lens model's fold."""
        return project_points(X, self.K, self.R, self.t, self.dist if distort else None)

    def in_image(self, uv, margin: float = 0.0):
        """Boolean mask of pixels inside the image (pixel centres 0..W-1, 0..H-1; NaN -> False)."""
        u, v = uv[..., 0], uv[..., 1]
        return ((u >= -0.5 + margin) & (u <= self.width - 0.5 - margin)
                & (v >= -0.5 + margin) & (v <= self.height - 0.5 - margin))

    def pixel_rays(self, uv: np.ndarray, undistort: bool = True) -> np.ndarray:
        """Unit world-frame ray directions through pixels uv (..., 2)."""
        uv = np.asarray(uv, dtype=np.float64)
        Kinv = np.linalg.inv(self.K)
        xy = (uv @ Kinv[:2, :2].T) + Kinv[:2, 2]
        if undistort:
            xy = undistort_normalized(xy, self.dist)
        d_cam = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        d_world = d_cam @ self.R  # R^T d for row vectors
        return d_world / np.linalg.norm(d_world, axis=-1, keepdims=True)

    def projection_matrix(self) -> np.ndarray:
        """3x4 P = K [R | t] (pinhole part only, as used by DLT triangulation)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])


# --- rigid transforms ---------------------------------------------------------------------------
def pose_matrix(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return pose_matrix(R.T, -R.T @ t)


def _elementary(a, i, j):
    """Rotation(s) by angle(s) a (any shape) in the (i, j) coordinate plane, (..., 3, 3), filled
    in place (fast for the many tiny per-frame arrays the motion library builds)."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    k = 3 - i - j
    R[..., k, k] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def rotation_x(a) -> np.ndarray:
    """Rotation(s) about x by angle(s) a (radians, any shape): (..., 3, 3)."""
    return _elementary(a, 1, 2)


def rotation_y(a) -> np.ndarray:
    """Rotation(s) about y by angle(s) a (radians, any shape): (..., 3, 3)."""
    return _elementary(a, 2, 0)


def rotation_z(a) -> np.ndarray:
    """Rotation(s) about z by angle(s) a (radians, any shape): (..., 3, 3)."""
    return _elementary(a, 0, 1)


def look_at_rotation(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """World->camera rotation (OpenCV axes) for a camera at `eye` looking at `target`."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    n = np.linalg.norm(z)
    if n < 1e-9:
        raise ValueError("look_at: eye and target coincide")
    z = z / n
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along `up`: pick any perpendicular
        x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])  # rows are camera axes in world coordinates


def lidar_look_at(eye, target) -> np.ndarray:
    """Sensor->world 4x4 pose for a Livox-frame LiDAR (x forward, y left, z up) aimed at target."""
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    x = target - eye
    x = x / np.linalg.norm(x)
    y = np.cross([0.0, 0.0, 1.0], x)
    if np.linalg.norm(y) < 1e-9:
        y = np.array([0.0, 1.0, 0.0])
    y = y / np.linalg.norm(y)
    z = np.cross(x, y)
    return pose_matrix(np.stack([x, y, z], axis=1), eye)


# --- the box (heading) frame -------------------------------------------------------------------
# A box (cx, cy, cz, l, w, h, yaw), a body or a sensor turned by `yaw` about z has its own frame:
# origin at its centre, x along its heading, y to its left, z up. These two functions are the one
# place that frame is computed (detection, crops, labels, augmentation, the scene's body frames).
def _cos_sin(yaw):
    if _is_torch(yaw):
        import torch

        return torch.cos(yaw), torch.sin(yaw)
    return np.cos(yaw), np.sin(yaw)


def _with_xy(x, y, rest):
    """(..., 2 + k): x, y and the k further coordinates `rest` (..., k) (None: none)."""
    if _is_torch(x):
        import torch

        xy = torch.stack([x, y], dim=-1)
        return xy if rest is None or rest.shape[-1] == 0 else torch.cat([xy, rest.to(xy.dtype)], dim=-1)
    if rest is None or rest.shape[-1] == 0:
        return np.stack([x, y], axis=-1)
    return np.concatenate([x[..., None], y[..., None], rest], axis=-1)


def _centre(centre, ref):
    return centre if centre is None or _is_torch(ref) else np.asarray(centre)


def to_box_frame(points, yaw, centre=None):
    """World points (..., D), D >= 2, into the frame turned by `yaw` (radians about z, broadcast
    against points[..., 0]) whose origin is `centre` (..., 2 or D), or the world origin when None
    (world offsets). x, y are rotated by -yaw; further coordinates only move by the centre's (none
    when it has two). NumPy or torch."""
    centre = _centre(centre, points)
    x, y, rest = points[..., 0], points[..., 1], points[..., 2:]
    if centre is not None:
        x, y = x - centre[..., 0], y - centre[..., 1]
        rest = rest - centre[..., 2:] if centre.shape[-1] > 2 else rest
    c, s = _cos_sin(yaw)
    return _with_xy(c * x + s * y, -s * x + c * y, rest)


def from_box_frame(local, yaw, centre=None):
    """Inverse of `to_box_frame`: box-frame points (..., D) back to the world (x, y rotated by
    yaw, then `centre` (..., 2 or D) added; None: world offsets). NumPy or torch."""
    centre = _centre(centre, local)
    c, s = _cos_sin(yaw)
    x, y, rest = local[..., 0], local[..., 1], local[..., 2:]
    if centre is None:
        return _with_xy(c * x - s * y, s * x + c * y, rest)
    return _with_xy(centre[..., 0] + c * x - s * y, centre[..., 1] + s * x + c * y,
                    rest + centre[..., 2:] if centre.shape[-1] > 2 else rest)


def world_to_box_frame(points: np.ndarray, box) -> np.ndarray:
    """Points (N, 3) in the frame of a yawed box (cx, cy, cz, l, w, h, yaw): origin at the box
    centre, x along its heading (length), y along its width, z up."""
    centre = np.array([float(box[0]), float(box[1]), float(box[2])])
    return to_box_frame(np.asarray(points, dtype=np.float64)[:, :3], float(box[6]), centre)


def points_in_box(points: np.ndarray, box, enlarge: float = 0.0) -> np.ndarray:
    """Boolean mask of points (N, 3) inside a yawed 3D box grown by `enlarge` metres per side."""
    length, width, height = (float(v) for v in box[3:6])
    local = world_to_box_frame(points, box)
    return ((np.abs(local[:, 0]) <= length / 2 + enlarge) & (np.abs(local[:, 1]) <= width / 2 + enlarge)
            & (np.abs(local[:, 2]) <= height / 2 + enlarge))


# --- batched torch cameras ----------------------------------------------------------------------
@dataclass
class CameraTensors:
    """A batch of rigs as torch tensors: B samples x V views, padded over views.

    K (B, V, 3, 3), R (B, V, 3, 3), t (B, V, 3), dist (B, V, 5), size (B, V, 2) [width, height]
    in pixels, valid (B, V) bool (False for padding views, which have K = R = I, t = 0, size 0 and
    so see nothing). Built by `stack_cameras`; the same OpenCV model as Camera, through
    `project_batched`.
    """

    K: Any
    R: Any
    t: Any
    dist: Any
    size: Any
    valid: Any

    @property
    def batch_size(self) -> int:
        return int(self.K.shape[0])

    @property
    def num_views(self) -> int:
        return int(self.K.shape[1])

    def project(self, X, distort: bool = True):
        """X (B, N, 3) (the same points for every view) or (B, V, N, 3) world points ->
        uv (B, V, N, 2) pixels (NaN behind the camera or beyond the lens fold), depth (B, V, N).
        Differentiable."""
        if X.dim() == 3:
            X = X[:, None]
        return project_batched(X, self.K, self.R, self.t, self.dist if distort else None)

    def in_image(self, uv, margin: float = 0.0):
        """(B, V, N) bool: pixel inside its view's image (as Camera.in_image; NaN -> False;
        padding views -> False)."""
        w = self.size[..., 0, None].to(uv.dtype)
        h = self.size[..., 1, None].to(uv.dtype)
        u, v = uv[..., 0], uv[..., 1]
        return ((u >= -0.5 + margin) & (u <= w - 0.5 - margin) & (v >= -0.5 + margin)
                & (v <= h - 0.5 - margin) & self.valid[..., None])

    def scaled(self, factor: float) -> "CameraTensors":
        """As Camera.scaled for every view (e.g. heatmap resolution)."""
        import torch

        size = torch.round(self.size.to(torch.float64) * factor).to(self.size.dtype)
        return CameraTensors(scale_intrinsics(self.K, factor), self.R, self.t, self.dist,
                             torch.where(self.valid[..., None], size, torch.zeros_like(size)),
                             self.valid)

    def with_world_rotated(self, rotation, pivot) -> "CameraTensors":
        """Every sample's cameras re-posed for its world rotated by rotation[b] (B, 3, 3) about
        pivot[b] (B, 3) (see repose_for_world_rotation)."""
        rot = rotation.to(self.R.dtype)[:, None].expand_as(self.R)
        c = pivot.to(self.t.dtype)[:, None].expand_as(self.t)
        R2, t2 = repose_for_world_rotation(self.R, self.t, rot, c)
        return CameraTensors(self.K, R2, t2, self.dist, self.size, self.valid)

    def to(self, *args, **kwargs) -> "CameraTensors":
        """Floating tensors follow `.to(...)` (device and/or dtype); size and valid keep theirs
        except for the device."""
        import torch

        def f(x):
            return x.to(*args, **kwargs)

        def dev(x):
            d = next((a for a in args if isinstance(a, (str, torch.device))), kwargs.get("device"))
            return x if d is None else x.to(d)

        return CameraTensors(f(self.K), f(self.R), f(self.t), f(self.dist), dev(self.size),
                             dev(self.valid))

    def __getitem__(self, index) -> "CameraTensors":
        """Sub-batch (index over samples: slice, int list or bool/long tensor)."""
        return CameraTensors(self.K[index], self.R[index], self.t[index], self.dist[index],
                             self.size[index], self.valid[index])

    def camera(self, b: int, v: int) -> Camera:
        """View v of sample b back as a NumPy Camera (padding views raise IndexError)."""
        if not bool(self.valid[b, v]):
            raise IndexError(f"view {v} of sample {b} is padding")
        w, h = (int(x) for x in self.size[b, v].tolist())
        return Camera(K=self.K[b, v].detach().cpu().double().numpy(),
                      R=self.R[b, v].detach().cpu().double().numpy(),
                      t=self.t[b, v].detach().cpu().double().numpy(), width=w, height=h,
                      dist=self.dist[b, v].detach().cpu().double().numpy())


def stack_cameras(rigs, num_views: int | None = None, dtype=None, device=None) -> CameraTensors:
    """CameraTensors from a list of B rigs (each a list of Camera, lengths may differ), padded to
    `num_views` (default: the longest rig) with invalid views. dtype default torch.float64."""
    import torch

    rigs = [list(r) for r in rigs]
    V = max([len(r) for r in rigs] + [0]) if num_views is None else int(num_views)
    if any(len(r) > V for r in rigs):
        raise ValueError(f"num_views: {V} is fewer than a rig's {max(len(r) for r in rigs)} cameras")
    B = len(rigs)
    K = np.tile(np.eye(3), (B, V, 1, 1))
    R = K.copy()
    t = np.zeros((B, V, 3))
    dist = np.zeros((B, V, 5))
    size = np.zeros((B, V, 2), np.int64)
    valid = np.zeros((B, V), bool)
    for b, rig in enumerate(rigs):
        for v, cam in enumerate(rig):
            K[b, v], R[b, v], t[b, v], dist[b, v] = cam.K, cam.R, cam.t, cam.dist[:5]
            size[b, v] = cam.width, cam.height
            valid[b, v] = True
    dtype = dtype or torch.float64

    def tt(a, dt=dtype):
        return torch.as_tensor(a, dtype=dt, device=device)

    return CameraTensors(tt(K), tt(R), tt(t), tt(dist), tt(size, torch.int64), tt(valid, torch.bool))


def camera_from_projection(P, width: int, height: int, name: str = "") -> Camera:
    """The pinhole Camera of a 3x4 projection matrix P = s K [R | t], s > 0 (RQ decomposition,
    signs fixed so that diag K > 0, then K[2, 2] = 1): points in front of the camera must have a
    positive third coordinate P X. A P whose rotation part is a mirror (det R < 0) is no camera:
    ValueError. Skew is kept in K[0, 1]."""
    from scipy.linalg import rq

    P = np.asarray(P, dtype=np.float64).reshape(3, 4)
    if not np.all(np.isfinite(P)):
        raise ValueError(f"camera {name}: projection matrix holds NaN or infinite values")
    K, R = rq(P[:, :3])
    D = np.diag(np.sign(np.diag(K)))
    K, R = K @ D, D @ R
    if np.linalg.det(R) < 0:  # a mirrored world (or P scaled by a negative number): no camera
        raise ValueError(f"camera {name}: projection matrix gives a mirrored camera (det R < 0)")
    t = np.linalg.solve(K, P[:, 3])
    return Camera(K=K / K[2, 2], R=R, t=t, width=width, height=height, name=name)
