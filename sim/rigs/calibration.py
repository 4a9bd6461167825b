"""Rigs from calibration files, and rigs to them.

    python -m sim.rigs import FILE --format licampose|licampose_sync|opencv [--lidar MODEL] \
        --out conf/rig/NAME.yaml [--floor-z Z] [--bounds XMIN XMAX YMIN YMAX] [--image-size W H]
    python -m sim.rigs export RIG --format opencv [--out FILE] [Hydra overrides]

Readers (each returns `CalibratedCamera`s; any missing, non-numeric or non-finite field, or an R
that is not a rotation, is a `CalibrationError` naming the file and the key):
- `licampose`: the LiCamPose calibration.json (BasketBall): keys "0".."n", each with R (3x3
  world->camera), T (3x1, m), fx fy cx cy, k [k1, k2, k3], p [p1, p2]. No image size in the file:
  `--image-size` (default 2048 x 1536, the dataset's cameras).
- `licampose_sync`: BasketBallSync's Unity clip matrices (a folder holding camera_<n>.txt, or the
  files): one 4x4 M per view acting on Unity (x, y_up, z); with q = (x, z, y, 1) and h = M q the
  pixel is u = W (h0/h3 + 1)/2, v = H (1 - (h1/h3 + 1)/2) and h3 the depth (FORMAT.md of the
  LiCamPose examples), i.e. the 3x4 projection P = [W/2 (M0 + M3); H/2 (M3 - M1); M3] A (A the
  axis swap), decomposed into K [R | t] exactly (sim.geometry.camera_from_projection); a skew
  below 1e-5 fx (the files' rounding) is dropped.
- `opencv`: OpenCV FileStorage YAML (`%YAML:1.0`, `!!opencv-matrix`) or JSON: one camera (top-level
  `camera_matrix`) or a mapping of camera name -> camera, each with camera_matrix (3x3),
  distortion_coefficients (4, 5 or more: k1 k2 p1 p2 [k3]; k4.. must be 0), R (3x3) or rvec
  (Rodrigues, 3), T (3) (X_cam = R X + T), and optional image_width / image_height and lidar_pose
  (4x4 LiDAR sensor -> world), or `lidar: "none"` for a camera-only node; an entry with a
  lidar_pose and no camera_matrix is a LiDAR-only node. `export` writes this format.

LiDARs: the file's LiDAR pose where it has one (opencv `lidar_pose`); otherwise each LiDAR stands
`--lidar-offset` (default 0.15 m straight up, world axes) from its camera centre, aimed along the
camera's optical axis; the rig file states which. `--lidar` sets every node's model (default: the
`lidar` group's, i.e. whatever the run selects).

World frame: the file's, shifted in z so that its floor (`--floor-z`, in the file's frame) is the
simulator's ground z = 0 (the BasketBall floor is z = -1.235: `--floor-z -1.235`). `--bounds` (in
the file's frame, x/y) is the area people move in; default: the floor area that at least two
cameras see (all cameras with fewer than two), within the cameras' x/y extent, shrunk by 10 %.
"""
from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.errors import UserError
from sim.geometry import Camera, camera_from_projection

DEFAULT_IMAGE_SIZE = (2048, 1536)   # the LiCamPose cameras
DEFAULT_LIDAR_OFFSET = (0.0, 0.0, 0.15)
FORMATS = ("licampose", "licampose_sync", "opencv")


class CalibrationError(UserError):
    """A calibration file that cannot describe a rig, named with the key at fault."""


@dataclass
class CalibratedCamera:
    name: str
    K: np.ndarray            # 3x3
    R: np.ndarray            # 3x3 world -> camera
    t: np.ndarray            # 3
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))   # k1 k2 p1 p2 k3
    lidar_pose: np.ndarray | None = None                            # 4x4 sensor -> world
    has_lidar: bool = True          # False: a camera-only node (opencv `lidar: none`)

    def camera(self) -> Camera:
        return Camera(K=self.K, R=self.R, t=self.t, width=self.width, height=self.height,
                      dist=self.dist, name=self.name)


@dataclass
class CalibratedLidar:
    """A LiDAR-only node of a calibration file (an opencv entry with `lidar_pose` and no camera)."""
    name: str
    pose: np.ndarray                # 4x4 sensor -> world


# --- checks -------------------------------------------------------------------------------------
def _plain_numbers(value) -> bool:
    """Whether `value` is a number or nested lists of numbers: JSON's true / false and numbers
    written as strings are refused, not read as 1.0 / 0.0 or parsed (a focal length `true`
    would otherwise become a 1 px camera without a word)."""
    if isinstance(value, (bool, str, bytes)) or value is None:
        return False
    if isinstance(value, (list, tuple)):
        return all(_plain_numbers(v) for v in value)
    return True


def _numbers(value, shape: tuple, where: str) -> np.ndarray:
    if not _plain_numbers(value):
        raise CalibrationError(f"{where}: expected numbers, got {str(value)[:60]!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"{where}: expected numbers, got {str(value)[:60]!r}") from None
    if shape and -1 not in shape and arr.size != int(np.prod(shape)):
        raise CalibrationError(f"{where}: expected {int(np.prod(shape))} numbers {shape}, got {arr.size}")
    arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(f"{where}: holds NaN or infinite values")
    return arr


def _rotation(R: np.ndarray, where: str, snap: bool = True) -> np.ndarray:
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if err > 1e-3 or abs(det - 1) > 1e-3:
        raise CalibrationError(f"{where}: not a rotation matrix (max |R R^T - I| = {err:.3g}, "
                               f"det = {det:.4g})")
    if err <= 1e-5 or not snap:  # kept exactly: cameras then reproduce the file's projection
        return R
    # a file rounded to a few digits (error <= 1e-3): the nearest rotation, so that the rig
    # validates at its own tolerance (1e-4); projections then differ by the file's rounding
    u, _, vt = np.linalg.svd(R)
    return u @ vt


def _need(mapping: dict, key: str, full_key: str):
    """mapping[key], or a CalibrationError naming `full_key` ("<file>: <camera>.<key>")."""
    if not isinstance(mapping, dict):
        raise CalibrationError(f"{full_key.rsplit('.', 1)[0]}: expected a mapping, got "
                               f"{type(mapping).__name__}")
    if key not in mapping:
        raise CalibrationError(f"{full_key}: missing")
    return mapping[key]


def _load_text(path: Path) -> str:
    if not path.is_file():
        raise CalibrationError(f"{path}: calibration file not found")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise CalibrationError(f"{path}: unreadable ({e})") from None


# --- readers ------------------------------------------------------------------------------------
def _pixels(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 1 <= value < 2**31 or value != int(value):
        raise CalibrationError(f"{where}: must be a whole number of pixels >= 1, got {value!r}")
    return int(value)


def read_licampose(path, image_size=DEFAULT_IMAGE_SIZE, *, snap_rotation: bool = True,
                   require_distortion: bool = True) -> list[CalibratedCamera]:
    """The one reader of LiCamPose calibration.json (the rig importer's and pipeline.io.licampose's).

    snap_rotation: an R rounded by the file (1e-5 < |R R^T - I| <= 1e-3) becomes the nearest
    rotation, as a rig needs; False keeps the file's R as it is (the capture's 2D poses were made
    with it). require_distortion=False reads a camera without k / p as distortion-free. A camera's
    optional `width` / `height` (pixels; pipeline.io.licampose_export writes them, the LiCamPose
    files have none) override `image_size` for that camera."""
    path = Path(path)
    text = _load_text(path)        # outside the try: its own errors are ValueErrors too
    try:
        calib = json.loads(text)
    except ValueError as e:
        raise CalibrationError(f"{path}: not JSON ({' '.join(str(e).split())[:100]})") from None
    if not isinstance(calib, dict) or not calib:
        raise CalibrationError(f'{path}: expected a JSON object of cameras keyed "0", "1", ...')
    bad = [k for k in calib if not str(k).isdigit()]
    if bad:
        raise CalibrationError(f"{path}: key {bad[0]!r} is not a camera number")
    cams = []
    for key in sorted(calib, key=int):
        c, where = calib[key], f"{path}: {key}"
        f = {k: _numbers(_need(c, k, f"{where}.{k}"), (), f"{where}.{k}") for k in ("fx", "fy", "cx", "cy")}
        if f["fx"] <= 0 or f["fy"] <= 0:
            raise CalibrationError(f"{where}.fx: focal lengths must be > 0")
        R = _rotation(_numbers(_need(c, "R", f"{where}.R"), (3, 3), f"{where}.R"), f"{where}.R",
                      snap=snap_rotation)
        T = _numbers(_need(c, "T", f"{where}.T"), (3,), f"{where}.T")
        k, p = (_numbers(_need(c, name, f"{where}.{name}") if require_distortion or name in c
                         else np.zeros(n), (n,), f"{where}.{name}") for name, n in (("k", 3), ("p", 2)))
        K = np.array([[f["fx"], 0, f["cx"]], [0, f["fy"], f["cy"]], [0, 0, 1.0]])
        width, height = (_pixels(c.get(name, default), f"{where}.{name}")
                         for name, default in zip(("width", "height"), image_size))
        cams.append(CalibratedCamera(f"camera_{key}", K, R, T, width, height,
                                     np.array([k[0], k[1], p[0], p[1], k[2]])))
    _warn_duplicates(path, cams)
    return cams


def _warn_duplicates(path, cams) -> None:
    """A camera calibrated exactly as an earlier one is most likely a copy-paste in the file: it
    would count one view twice (in triangulation, the 2D loss and the heatmap fusion), so say so."""
    for j, b in enumerate(cams):
        for a in cams[:j]:
            if np.array_equal(a.K, b.K) and np.array_equal(a.R, b.R) and np.array_equal(a.t, b.t):
                warnings.warn(f"{path}: {b.name} has the same calibration as {a.name} (a duplicated "
                              "entry? it counts that view twice)", RuntimeWarning, stacklevel=3)
                break


UNITY_TO_ZUP = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=np.float64)


def clip_matrix_projection(M, width: int = DEFAULT_IMAGE_SIZE[0],
                           height: int = DEFAULT_IMAGE_SIZE[1]) -> np.ndarray:
    """3x4 map of z-up homogeneous points to homogeneous pixels of a Unity clip matrix (see the
    module doc; pixel coordinates exactly as the LiCamPose format states them)."""
    M = np.asarray(M, dtype=np.float64).reshape(4, 4)
    return np.stack([width / 2 * (M[0] + M[3]), height / 2 * (M[3] - M[1]), M[3]]) @ UNITY_TO_ZUP


def read_licampose_sync(paths, image_size=DEFAULT_IMAGE_SIZE) -> list[CalibratedCamera]:
    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    files = []
    for p in paths:
        if p.is_dir():
            found = sorted(p.glob("camera_*.txt"), key=lambda q: int(re.sub(r"\D", "", q.stem) or 0))
            if not found:
                raise CalibrationError(f"{p}: no camera_<n>.txt clip matrices in this folder")
            files += found
        else:
            files.append(p)
    cams = []
    W, H = int(image_size[0]), int(image_size[1])
    for f in files:
        text = _load_text(f)
        try:
            values = [float(v) for v in text.split()]
        except ValueError:
            raise CalibrationError(f"{f}: expected 16 numbers (a 4x4 clip matrix)") from None
        if len(values) != 16:
            raise CalibrationError(f"{f}: expected 16 numbers (a 4x4 clip matrix), got {len(values)}")
        M = _numbers(values, (4, 4), str(f))
        try:
            cam = camera_from_projection(clip_matrix_projection(M, W, H), W, H, name=f.stem)
        except (ValueError, np.linalg.LinAlgError) as e:
            raise CalibrationError(f"{f}: {e}") from None
        # The example files print 5-6 digits, which leaves a skew of a few 1e-3 (< 0.01 px over
        # the image): dropped. A real skew is refused (the renderer has no skew).
        if abs(cam.K[0, 1]) > 1e-5 * cam.K[0, 0]:
            raise CalibrationError(f"{f}: the clip matrix has pixel skew {cam.K[0, 1]:.3g}, which "
                                   "the simulator's cameras do not model")
        K = cam.K.copy()
        K[0, 1] = 0.0
        cams.append(CalibratedCamera(cam.name, K, _rotation(cam.R, str(f)), cam.t, W, H))
    return cams


class _OpenCVLoader:
    """PyYAML loader for OpenCV FileStorage YAML (`%YAML:1.0` header, `!!opencv-matrix` nodes)."""

    @staticmethod
    def load(text: str, where: str):
        import yaml

        class Loader(yaml.SafeLoader):
            pass

        def matrix(loader, node):
            m = loader.construct_mapping(node, deep=True)
            rows, cols = int(m.get("rows", 0)), int(m.get("cols", 0))
            data = m.get("data", [])
            try:
                return np.asarray(data, dtype=np.float64).reshape(rows, cols).tolist()
            except ValueError:
                raise CalibrationError(f"{where}: an opencv-matrix of {rows}x{cols} holds "
                                       f"{len(data)} values") from None

        for tag in ("tag:yaml.org,2002:opencv-matrix", "!opencv-matrix"):
            Loader.add_constructor(tag, matrix)
        text = re.sub(r"^%YAML[: ]1\.0\s*\n", "", text)
        try:
            return yaml.load(text, Loader=Loader)
        except yaml.YAMLError as e:
            raise CalibrationError(f"{where}: not YAML ({' '.join(str(e).split())[:100]})") from None


def _opencv_value(v):
    """JSON FileStorage writes matrices as {type_id: opencv-matrix, rows, cols, dt, data}."""
    if isinstance(v, dict) and v.get("type_id") == "opencv-matrix":
        return np.asarray(v.get("data", []), dtype=np.float64).reshape(int(v["rows"]), int(v["cols"])).tolist()
    return v


def _rodrigues(rvec: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(rvec))
    if theta < 1e-12:
        return np.eye(3)
    k = rvec / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(theta) * Kx + (1 - math.cos(theta)) * Kx @ Kx


def read_opencv(path, image_size=DEFAULT_IMAGE_SIZE) -> list[CalibratedCamera]:
    path = Path(path)
    text = _load_text(path)
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except ValueError as e:
            raise CalibrationError(f"{path}: not JSON ({' '.join(str(e).split())[:100]})") from None
    else:
        data = _OpenCVLoader.load(text, str(path))
    if not isinstance(data, dict) or not data:
        raise CalibrationError(f"{path}: expected a mapping of camera settings")
    if "camera_matrix" in data:
        entries = {path.stem: data}
    else:
        entries = {k: v for k, v in data.items() if isinstance(v, dict)}
        if not entries:
            raise CalibrationError(f"{path}: camera_matrix: missing (neither one camera nor a "
                                   "mapping of cameras)")
    cams = []
    for name, c in entries.items():
        prefix = "" if "camera_matrix" in data else f"{name}."

        def key(k, prefix=prefix):
            return f"{path}: {prefix}{k}"

        c = {k: _opencv_value(v) for k, v in c.items()}
        if "camera_matrix" not in c and "lidar_pose" in c:   # a LiDAR-only node (export writes these)
            pose = _numbers(c["lidar_pose"], (4, 4), key("lidar_pose"))
            pose[:3, :3] = _rotation(pose[:3, :3], key("lidar_pose"))
            cams.append(CalibratedLidar(str(name), pose))
            continue
        K = _numbers(_need(c, "camera_matrix", key("camera_matrix")), (3, 3), key("camera_matrix"))
        if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[1, 0]) + abs(K[2, 0]) + abs(K[2, 1]) > 0 or K[2, 2] != 1:
            raise CalibrationError(f"{key('camera_matrix')}: expected [[fx, 0, cx], [0, fy, cy], "
                                   "[0, 0, 1]] with fx, fy > 0")
        if abs(K[0, 1]) > 1e-9:
            raise CalibrationError(f"{key('camera_matrix')}: pixel skew is not modelled (K[0][1] must be 0)")
        d = _numbers(c.get("distortion_coefficients", [0.0] * 5), (-1,), key("distortion_coefficients"))
        if d.size < 4 or np.any(d[5:] != 0):
            raise CalibrationError(f"{key('distortion_coefficients')}: expected k1 k2 p1 p2 [k3] "
                                   "(the rational/thin-prism terms k4.. are not modelled)")
        dist = np.zeros(5)
        dist[:min(5, d.size)] = d[:5]
        if "R" in c:
            R = _numbers(c["R"], (3, 3), key("R"))
        elif "rvec" in c:
            R = _rodrigues(_numbers(c["rvec"], (3,), key("rvec")))
        else:
            raise CalibrationError(f"{key('R')}: missing (give R or rvec)")
        R = _rotation(R, key("R"))
        tk = next((k for k in ("T", "tvec", "t") if k in c), None)
        if tk is None:
            raise CalibrationError(f"{key('T')}: missing")
        T = _numbers(c[tk], (3,), key(tk))
        w = c.get("image_width", image_size[0])
        h = c.get("image_height", image_size[1])
        if isinstance(w, bool) or isinstance(h, bool) or not all(
                isinstance(v, (int, float)) and v >= 1 and float(v).is_integer() for v in (w, h)):
            raise CalibrationError(f"{key('image_width')}: image size must be positive integers")
        lidar = None
        if "lidar_pose" in c:
            lidar = _numbers(c["lidar_pose"], (4, 4), key("lidar_pose"))
            lidar[:3, :3] = _rotation(lidar[:3, :3], key("lidar_pose"))
        has_lidar = c.get("lidar", "") != "none"              # `lidar: none`: a camera-only node
        if not has_lidar and lidar is not None:
            raise CalibrationError(f"{key('lidar')}: none, but the camera has a lidar_pose")
        cams.append(CalibratedCamera(str(name), K, R, T, int(w), int(h), dist, lidar, has_lidar))
    return cams


READERS = {"licampose": read_licampose, "licampose_sync": read_licampose_sync, "opencv": read_opencv}


# --- rig files ----------------------------------------------------------------------------------
def _shift(cams: list[CalibratedCamera], floor_z: float) -> list[CalibratedCamera]:
    """Move the world so the file's floor z = floor_z becomes z = 0: X_sim = X_file - (0, 0, floor_z)."""
    off = np.array([0.0, 0.0, floor_z])
    out = []
    for c in cams:
        if isinstance(c, CalibratedLidar):
            pose = c.pose.copy()
            pose[:3, 3] -= off
            out.append(CalibratedLidar(c.name, pose))
            continue
        lidar = None
        if c.lidar_pose is not None:
            lidar = c.lidar_pose.copy()
            lidar[:3, 3] -= off
        out.append(CalibratedCamera(c.name, c.K, c.R, c.t + c.R @ off, c.width, c.height, c.dist, lidar,
                                    c.has_lidar))
    return out


def estimate_bounds(cams: list[Camera]) -> list[float]:
    """Floor area (x/y, z = 0 and 1.8 m) that >= 2 cameras see, inside the cameras' x/y extent,
    shrunk by 10 % towards its centre."""
    centres = np.array([c.center for c in cams])
    lo, hi = centres[:, :2].min(0), centres[:, :2].max(0)
    span = np.maximum(hi - lo, 2.0)
    mid = (lo + hi) / 2
    gx, gy = np.meshgrid(np.linspace(mid[0] - span[0] / 2, mid[0] + span[0] / 2, 61),
                         np.linspace(mid[1] - span[1] / 2, mid[1] + span[1] / 2, 61))
    xy = np.stack([gx.ravel(), gy.ravel()], 1)
    seen = np.zeros(len(xy), dtype=int)
    for cam in cams:
        ok = np.ones(len(xy), dtype=bool)
        for z in (0.0, 1.8):
            uv, depth = cam.project(np.c_[xy, np.full(len(xy), z)], distort=False)
            ok &= cam.in_image(uv) & (depth > 0)
        seen += ok
    need = min(2, len(cams))
    pts = xy[seen >= need]
    if len(pts) == 0:
        raise CalibrationError("bounds: no floor area is seen by the cameras within their x/y "
                               "extent; give --bounds XMIN XMAX YMIN YMAX")
    a, b = pts.min(0), pts.max(0)
    c, h = (a + b) / 2, (b - a) / 2 * 0.9
    return [round(float(v), 3) for v in (c[0] - h[0], c[0] + h[0], c[1] - h[1], c[1] + h[1])]


def _r(v):
    """Plain floats (12 significant digits: far below any calibration's precision) for YAML."""
    return [_r(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else float(f"{float(v):.12g}") + 0.0


def rig_mapping(cams: list[CalibratedCamera], name: str, floor_z: float = 0.0, bounds=None,
                lidar: str | None = None, lidar_offset=DEFAULT_LIDAR_OFFSET,
                num_people: int = 4) -> dict:
    """A rig config (conf/rig/*.yaml mapping) of calibrated cameras (and LiDAR-only nodes,
    CalibratedLidar); validated by the caller."""
    if not any(isinstance(c, CalibratedCamera) for c in cams) and (bounds is None or not cams):
        raise CalibrationError("no cameras in the calibration" + (" (only LiDARs: give --bounds)" if cams else ""))
    nodes_in = _shift(cams, floor_z)
    cams = [c for c in nodes_in if isinstance(c, CalibratedCamera)]
    for c in cams:
        z = float(c.camera().center[2])
        if z <= 0.05:
            raise CalibrationError(f"{c.name}: the camera centre is {z:.3f} m above the floor "
                                   f"(--floor-z {floor_z:g}): give the floor's z in the file's frame")
    if bounds is None:
        bounds = estimate_bounds([c.camera() for c in cams])
    else:  # x/y: the shift is along z only
        bounds = [float(v) for v in bounds]
    nodes = []
    for c in nodes_in:
        if isinstance(c, CalibratedLidar):
            # a node is posed by its camera's extrinsics: here a camera-less one standing at the LiDAR
            R = c.pose[:3, :3].T
            node = {"name": c.name, "extrinsics": {"R": _r(R), "t": _r(-R @ c.pose[:3, 3])},
                    "camera": None, "lidar_pose": _r(c.pose)}
            if lidar is not None:
                node["lidar"] = lidar
            nodes.append(node)
            continue
        node = {"name": c.name,
                "extrinsics": {"R": _r(c.R), "t": _r(c.t)},
                "camera": {"width": int(c.width), "height": int(c.height), "fx": _r(c.K[0, 0]),
                           "fy": _r(c.K[1, 1]), "cx": _r(c.K[0, 2]), "cy": _r(c.K[1, 2]),
                           "dist": _r(c.dist)}}
        if not c.has_lidar:
            node["lidar"] = None
        elif c.lidar_pose is not None:
            node["lidar_pose"] = _r(c.lidar_pose)
        else:
            node["lidar_offset"] = [float(v) for v in lidar_offset]
        if lidar is not None and c.has_lidar:
            node["lidar"] = lidar
        nodes.append(node)
    return {"name": name, "bounds": [float(v) for v in bounds], "num_people": int(num_people),
            "props": [], "nodes": nodes}


def import_rig(path, fmt: str, name: str | None = None, floor_z: float = 0.0, bounds=None,
               lidar: str | None = None, lidar_offset=DEFAULT_LIDAR_OFFSET, num_people: int = 4,
               image_size=DEFAULT_IMAGE_SIZE) -> tuple[dict, str]:
    """(rig mapping, header comment) of a calibration file; the mapping is validated as a rig."""
    if fmt not in READERS:
        raise CalibrationError(f"--format: unknown format {fmt!r}; choose one of {list(FORMATS)}")
    if lidar is not None:
        from sim.lidar import LIDAR_MODELS

        if lidar not in LIDAR_MODELS:
            raise CalibrationError(f"--lidar: unknown model {lidar!r}; choose one of {sorted(LIDAR_MODELS)}")
    cams = READERS[fmt](path, image_size)
    name = name or re.sub(r"[^A-Za-z0-9_]+", "_", Path(path).stem if Path(path).is_file() else Path(path).name).lower()
    rig = rig_mapping(cams, name, floor_z, bounds, lidar, lidar_offset, num_people)
    validate_rig(rig, str(path))
    from_file = any(isinstance(c, CalibratedLidar) or c.lidar_pose is not None for c in cams)
    lidars = ("LiDAR poses from the file (lidar_pose)." if from_file else
              f"No LiDAR poses in the file: each LiDAR stands {list(lidar_offset)} m (world axes) from "
              "its camera centre, aimed along the optical axis (lidar_offset).")
    n_cams = sum(isinstance(c, CalibratedCamera) for c in cams)
    only = len(cams) - n_cams
    header = (f"Imported by `python -m sim.rigs import {path} --format {fmt}` ({n_cams} cameras"
              + (f", {only} LiDAR-only node{'s' if only > 1 else ''}" if only else "") + ").\n"
              f"World frame: the file's, shifted by {0.0 - floor_z:+g} m in z so the floor (z = {floor_z:g} "
              f"there) is z = 0.\n{lidars}\nLiDAR model: "
              f"{lidar if lidar else 'the lidar group (pick one with lidar=..., or import with --lidar)'}.")
    return rig, header


def validate_rig(rig: dict, where: str) -> None:
    """Validate a rig mapping as the simulator would (RigConfig + per-node sensors + visibility)."""
    from sim.config import ConfigError, RigConfig, build_dataclass, check_cameras_see_scene
    from sim.rigs import build_cameras, node_camera_config

    try:
        cfg = build_dataclass(RigConfig, rig, "rig")
        for i in range(len(cfg.nodes)):
            node_camera_config(cfg, i)
        build_cameras(cfg)
        check_cameras_see_scene(cfg)
    except ConfigError as e:
        raise CalibrationError(f"{where}: {e}") from None


def lens_warnings(rig: dict) -> list[str]:
    """One line per camera whose lens model folds back (sim.geometry.lens_fold_radius) within
    84 deg off-axis: inside the image (those pixels have no ray; the renderer leaves them empty),
    or outside it (the projection treats a point further off-axis than the fold as unseen,
    sim.geometry.on_lens_branch, where the polynomial would put it back into the image). A
    calibration is fitted on the image only, so a strong lens often folds just beyond it: the
    simulator takes the model as it is, so the user is told where it stops."""
    from sim.config import RigConfig, build_dataclass
    from sim.geometry import lens_fold_radius, undistort_normalized
    from sim.rigs import build_cameras

    lines = []
    for cam in build_cameras(build_dataclass(RigConfig, rig, "rig")):
        if not np.any(cam.dist) or not math.isfinite(fold := lens_fold_radius(cam.dist)):
            continue
        K = cam.K
        corners = np.array([[(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]]
                            for u in (0, cam.width - 1) for v in (0, cam.height - 1)])
        reach = np.hypot(*undistort_normalized(corners, cam.dist).T)     # NaN: beyond the fold
        fold_deg = math.degrees(math.atan(fold))
        if not np.isfinite(reach).all() or reach.max() >= fold:
            lines.append(f"camera {cam.name}: its lens model folds back at {fold_deg:.0f} deg off-axis, inside "
                         "the image: the pixels beyond have no ray (rendered empty)")
        else:
            lines.append(f"camera {cam.name}: its lens model folds back at {fold_deg:.0f} deg off-axis (the image "
                         f"reaches {math.degrees(math.atan(reach.max())):.0f} deg): this camera treats a point further "
                         "off-axis as unseen (the polynomial would project it back into the image)")
    return lines


def write_rig_yaml(rig: dict, header: str, out) -> Path:
    import yaml

    from sim.atomic import write_text_atomic

    out = Path(out)
    body = yaml.safe_dump(rig, sort_keys=False, default_flow_style=None, width=110)
    text = "".join(f"# {line}\n" for line in header.splitlines()) + body
    write_text_atomic(out, text)
    return out


# --- export -------------------------------------------------------------------------------------
def _cv_matrix(a) -> str:
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    data = ", ".join(repr(float(v)) for v in a.ravel())
    return f"!!opencv-matrix\n   rows: {a.shape[0]}\n   cols: {a.shape[1]}\n   dt: d\n   data: [ {data} ]"


def export_opencv(cameras: list[Camera], lidars: dict | None = None) -> str:
    """OpenCV FileStorage YAML of the rig's cameras and, by node name, their LiDAR poses: a camera
    whose node has no LiDAR says `lidar: "none"`, a LiDAR-only node is an entry with `lidar_pose`
    alone, so import gives the rig back node for node. `lidars`: {node name: 4x4 pose}, or None
    (cameras only, each then imported with a LiDAR at lidar_offset)."""
    # with the LiDAR poses given, a camera absent from them is a camera-only node; without them,
    # nothing is said and import gives every camera a LiDAR at lidar_offset
    lidar_poses_given = lidars is not None
    lidars = lidars or {}
    lines = ["%YAML:1.0", "---"]
    for cam in cameras:
        name = re.sub(r"[^A-Za-z0-9_]", "_", cam.name) or "camera"
        lines += [f"{name}:", f"   image_width: {cam.width}", f"   image_height: {cam.height}",
                  f"   camera_matrix: {_cv_matrix(cam.K)}".replace("\n", "\n   "),
                  f"   distortion_coefficients: {_cv_matrix(cam.dist[None])}".replace("\n", "\n   "),
                  f"   R: {_cv_matrix(cam.R)}".replace("\n", "\n   "),
                  f"   T: {_cv_matrix(cam.t[:, None])}".replace("\n", "\n   ")]
        if cam.name in lidars:
            lines.append(f"   lidar_pose: {_cv_matrix(lidars[cam.name])}".replace("\n", "\n   "))
        elif lidar_poses_given:
            lines.append('   lidar: "none"')
    names = {c.name for c in cameras}
    for lname, pose in lidars.items():
        if lname not in names:
            key = re.sub(r"[^A-Za-z0-9_]", "_", lname) or "lidar"
            lines += [f"{key}:", f"   lidar_pose: {_cv_matrix(pose)}".replace("\n", "\n   ")]
    return "\n".join(lines) + "\n"
