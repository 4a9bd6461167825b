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


def distort_normalized(xy, dist):
    """Apply OpenCV radial-tangential distortion to normalised image coordinates (..., 2)."""
    k1, k2, p1, p2, k3 = (dist[i] for i in range(5))
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    if type(xy).__module__.startswith("torch"):
        import torch

        return torch.stack([xd, yd], dim=-1)
    return np.stack([xd, yd], axis=-1)


def undistort_normalized(xy_d: np.ndarray, dist: np.ndarray, iterations: int = 20) -> np.ndarray:
    """Invert `distort_normalized` by fixed-point iteration (as OpenCV's undistortPoints does)."""
    xy = np.array(xy_d, dtype=np.float64, copy=True)
    if not np.any(dist):
        return xy
    for _ in range(iterations):
        err = distort_normalized(xy, dist) - xy_d
        xy = xy - err
    return xy


def project_points(X, K, R, t, dist=None, min_depth: float = 1e-6):
    """Project world points X (..., 3) to pixels. Returns (uv (..., 2), depth (...)).

    Points at or behind the camera (depth <= min_depth) get uv = NaN so callers cannot mistake them
    for image points. Works on NumPy arrays and torch tensors alike (parameters follow X's type).
    """
    K, R, t = _like(K, X), _like(R, X), _like(t, X)
    Xc = X @ R.T + t
    depth = Xc[..., 2]
    safe = depth > min_depth
    if type(X).__module__.startswith("torch"):
        import torch

        denom = torch.where(safe, depth, torch.ones_like(depth))
        xy = Xc[..., :2] / denom[..., None]
    else:
        denom = np.where(safe, depth, 1.0)
        xy = Xc[..., :2] / denom[..., None]
    if dist is not None and np.any(np.asarray(dist if not hasattr(dist, "cpu") else dist.cpu())):
        xy = distort_normalized(xy, _like(dist, X))
    u = K[0, 0] * xy[..., 0] + K[0, 1] * xy[..., 1] + K[0, 2]
    v = K[1, 1] * xy[..., 1] + K[1, 2]
    if type(X).__module__.startswith("torch"):
        import torch

        uv = torch.stack([u, v], dim=-1)
        nan = torch.full_like(uv, float("nan"))
        uv = torch.where(safe[..., None], uv, nan)
    else:
        uv = np.stack([u, v], axis=-1)
        uv = np.where(safe[..., None], uv, np.nan)
    return uv, depth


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
        K = self.K.copy()
        K[0, 0] *= factor
        K[1, 1] *= factor
        K[0, 1] *= factor
        K[0, 2] = (K[0, 2] + 0.5) * factor - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * factor - 0.5
        return Camera(K=K, R=self.R, t=self.t, width=int(round(self.width * factor)),
                      height=int(round(self.height * factor)), dist=self.dist, name=self.name)

    # --- projection -----------------------------------------------------------------------------
    def project(self, X, distort: bool = True):
        """World points (..., 3) -> (pixels (..., 2), depth (...)). NaN pixels behind the camera."""
        return project_points(X, self.K, self.R, self.t, self.dist if distort else None)

    def world_to_camera(self, X):
        return X @ _like(self.R, X).T + _like(self.t, X)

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


def transform_points(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to points (..., 3)."""
    return X @ T[:3, :3].T + T[:3, 3]


def rotation_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rotation_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rotation_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def yaw_pitch_roll(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Sensor->world rotation from yaw (about z), pitch (about y, positive tilts x-forward down
    for the Livox frame: x forward, y left, z up) and roll (about x), applied roll first."""
    return rotation_z(yaw) @ rotation_y(pitch) @ rotation_x(roll)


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


def yaw_of_rotation(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))
