"""Importer for the public LiCamPose dataset layouts (licampose_examples/FORMAT.md).

    frame = load_licampose(root, frame=0)      # layout detected from the folder's contents
    frame.cameras, frame.points, frame.person_ids, frame.person_points, frame.det2d, frame.joints15

BasketBall (real capture). Cameras come from calibration.json (R world->camera, T, fx fy cx cy; the
lens distortion k, p is kept in `meta["distortion"]` (zeros where the file has none) but NOT
applied, because the provided 2D poses are already undistorted: projecting with k = p = 0 puts
person 001's points on its 2D pose, FORMAT.md). Scene
cloud: points_pcd_roi/{t:06d}.pcd (ASCII PCD); per-person clouds: points_ped/{t:06d}_{ped:03d}.ply;
2D poses: pose_2d_ped/camera_{c}/{t:06d}_{ped:03d}.json.

BasketBallSync (Unity synthetic). Each view's 4x4 clip matrix M (images/camera_{v}.txt, acting on
Unity (x, y_up, z)) defines, exactly as FORMAT.md says, q = (x, z, y, 1), h = M q,
u = W (h0/h3 + 1) / 2, v = H (1 - (h1/h3 + 1) / 2). That is the 3x4 projective map
P = [W/2 (M0 + M3); H/2 (M3 - M1); M3] A (A the axis swap), whose third row is the metric depth, so
it is an exact pinhole camera: RQ-decomposing P[:, :3] = K R (signs fixed so that diag K > 0,
K[2,2] = 1) and t = K^-1 P[:, 3] gives a sim.geometry.Camera that reproduces the matrix projection
(to float precision; tested). Per-person clouds points_ped/{ped}/{t:05d}.ply; 2D predictions
pred_2d_folder/{ped}/{view}/{t:05d}.json; 3D labels joints/{ped}/joints_{t}.txt (Unity y-up,
reordered to (x, z, y)) when present, with the neck set to the shoulder midpoint (the project's one
neck, sim.skeleton.neck_from_shoulders; the provided 2D poses, ViTPose-derived, already have it).

Missing 2D detections are NaN with score 0, as everywhere in the project. Bad input (a frame the
folder does not hold, a calibration value that is not a finite number, 2D poses for a view the
calibration does not cover, a malformed file) raises sim.dataset.DatasetError naming the file;
nothing is dropped silently.
"""
from __future__ import annotations

import json
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.io.clouds import finite_rows, read_cloud
from sim.dataset import DatasetError
from sim.geometry import Camera, camera_from_projection
from sim.rigs.calibration import CalibrationError, clip_matrix_projection, read_licampose
from sim.skeleton import J15, neck_from_shoulders

NUM_JOINTS = 15
NECK = J15["neck"]
IMAGE_SIZE = (2048, 1536)  # both layouts (FORMAT.md)


@dataclass
class LiCamPoseFrame:
    layout: str                          # "basketball" | "basketball_sync"
    index: int
    cameras: list[Camera]                # full-resolution, distortion-free (see module docstring)
    points: np.ndarray                   # (N, 3) scene cloud, or all person clouds when absent (meta["scene_cloud"])
    person_ids: np.ndarray               # (P,)
    person_points: list[np.ndarray]      # P x (n_p, 3)
    det2d: np.ndarray                    # (P, V, 15, 3) [u, v, score], NaN + 0 when missing
    joints15: np.ndarray | None = None   # (P, 15, 3) when labels exist
    image_paths: list[Path | None] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    intensity: np.ndarray | None = None  # (N,) of `points`, when the scene cloud has an intensity field


# --- file readers -------------------------------------------------------------------------------
def _finite_rows(points: np.ndarray, path) -> np.ndarray:
    """The rows with finite x, y, z (pipeline.io.clouds.finite_rows: the others dropped with a
    warning naming the file)."""
    finite = finite_rows(points, path, stacklevel=3)
    return points if finite.all() else points[finite]


def read_pcd(path) -> np.ndarray:
    """PCD -> (N, F) float32: x, y, z and intensity when the file has it (pipeline.io.clouds);
    rows with a non-finite coordinate dropped with a warning (_finite_rows)."""
    points, intensity = read_cloud(path)
    cloud = points if intensity is None else np.column_stack([points, intensity]).astype(np.float32)
    return _finite_rows(cloud, path)


def read_ply_xyz(path) -> np.ndarray:
    """Vertex x, y, z of a PLY file (binary or ASCII), via the project's one cloud reader; rows
    with a non-finite coordinate dropped with a warning (_finite_rows)."""
    return _finite_rows(read_cloud(path)[0].astype(np.float64), path)


def read_pose_json(path) -> np.ndarray:
    """15 [u, v, score] triples -> (15, 3) float64."""
    path = Path(path)
    try:
        arr = np.asarray(json.loads(path.read_text()), dtype=np.float64)
    except (OSError, UnicodeDecodeError, ValueError, TypeError) as e:   # JSONDecodeError is a ValueError
        raise DatasetError(f"{path}: not a JSON list of [u, v, score] ({' '.join(str(e).split())[:120]})") from None
    if arr.shape != (NUM_JOINTS, 3):
        raise DatasetError(f"{path}: expected {NUM_JOINTS} [u, v, score] triples, got shape {arr.shape}")
    bad = ~np.isfinite(arr).all(axis=1) & ~(arr[:, 2] <= 0)   # NaN/inf u, v or score, not a marked miss
    if bad.any():
        warnings.warn(f"{path}: {int(bad.sum())} joint(s) with a non-finite u, v or score read as missing",
                      RuntimeWarning, stacklevel=2)
        arr[bad] = [np.nan, np.nan, 0.0]
    # a joint with score <= 0 (e.g. [0, 0, 0]) is missing: NaN with score 0, the project's convention
    arr[~(arr[:, 2] > 0)] = [np.nan, np.nan, 0.0]
    return arr


def _missing_det():
    d = np.full((NUM_JOINTS, 3), np.nan)
    d[:, 2] = 0.0
    return d


# --- cameras ------------------------------------------------------------------------------------
def cameras_from_calibration(path, width: int = IMAGE_SIZE[0], height: int = IMAGE_SIZE[1],
                             apply_distortion: bool = False) -> list[Camera]:
    """LiCamPose calibration.json (keys "0".."n") -> Cameras ordered by key, read by the project's
    one reader (sim.rigs.calibration.read_licampose) with the file's R kept as it is, k, p optional
    and each camera's optional width / height (else width x height). apply_distortion=False
    (default) is what the undistorted 2D poses need (FORMAT.md)."""
    return [_camera(c, apply_distortion) for c in _read_calibration(path, width, height)]


def _read_calibration(path, width: int = IMAGE_SIZE[0], height: int = IMAGE_SIZE[1]) -> list:
    try:
        return read_licampose(path, (width, height), snap_rotation=False, require_distortion=False)
    except CalibrationError as e:
        raise DatasetError(str(e)) from None


def _camera(c, apply_distortion: bool) -> Camera:
    return Camera(K=c.K, R=c.R, t=c.t, width=c.width, height=c.height,
                  dist=c.dist if apply_distortion else np.zeros(5), name=c.name)


def camera_from_clip_matrix(M: np.ndarray, width: int = IMAGE_SIZE[0], height: int = IMAGE_SIZE[1],
                            name: str = "") -> Camera:
    """An exact pinhole Camera equivalent to a Unity clip matrix (see module docstring)."""
    return camera_from_projection(clip_matrix_projection(M, width, height), width, height, name=name)


# --- layouts ------------------------------------------------------------------------------------
def detect_layout(root) -> str:
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: no such folder")
    if (root / "pose_2d_ped").is_dir() or (root / "points_pcd_roi").is_dir():
        return "basketball"
    if (root / "pred_2d_folder").is_dir() or (root / "images" / "camera_1.txt").is_file():
        return "basketball_sync"
    raise DatasetError(f"{root}: not a LiCamPose BasketBall or BasketBallSync folder "
                     "(no pose_2d_ped/, points_pcd_roi/, pred_2d_folder/ or images/camera_1.txt)")


def _find_calibration(root: Path, name: str) -> Path:
    for cand in (root / "calibration.json", root / "datasets/calibrations" / name / "calibration.json",
                 root.parent / "datasets/calibrations" / name / "calibration.json"):
        if cand.is_file():
            return cand
    raise DatasetError(f"{root}: calibration.json not found (looked in the folder and "
                     f"../datasets/calibrations/{name}/)")


def _check_frame(root: Path, frame: int, present: set[int], what: str):
    """DatasetError unless `frame` is one of the frames found in the folder."""
    if frame in present:
        return
    if not present:
        raise DatasetError(f"{root}: no frames found ({what})")
    raise DatasetError(f"{root}: frame {frame} not found ({len(present)} frames, {min(present)} to "
                       f"{max(present)}, in {what})")


def _frame_numbers(paths, pattern: str) -> set[int]:
    return {int(m.group(1)) for p in paths if (m := re.fullmatch(pattern, p.name))}


def _by_number(folder: Path, pattern: str, dirs: bool = False) -> dict[tuple[int, ...], Path]:
    """The files (or with `dirs`, folders) of `folder` whose names fullmatch `pattern`, keyed by
    its groups read as numbers: frames and persons are found by number (000001_002.ply and
    1_2.ply are frame 1's person 2), so they are read under the names they were found by, never
    looked up by a padded name that may not be theirs. Two names for one key are a DatasetError
    naming both; a folder that does not exist has none. One listing, no stat per entry (the
    folders hold every frame's files and are listed once per frame)."""
    found: dict[tuple[int, ...], Path] = {}
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except (FileNotFoundError, NotADirectoryError):
        return found
    for e in entries:
        m = re.fullmatch(pattern, e.name)
        if m and e.is_dir() == dirs:
            key = tuple(int(g) for g in m.groups())
            if key in found:
                raise DatasetError(f"{e.path}: names the same {'frame and person' if len(key) > 1 else 'number'} as "
                                   f"{found[key].name}; keep one of the two")
            found[key] = Path(e.path)
    return found


def _by_one_number(folder: Path, pattern: str, dirs: bool = False) -> dict[int, Path]:
    """_by_number for a pattern of one number (a person, view or frame): {number: path}."""
    return {key[0]: p for key, p in _by_number(folder, pattern, dirs).items()}


_FRAME_SOURCES = {"basketball": "points_ped/, pose_2d_ped/, points_pcd_roi/",
                  "basketball_sync": "points_ped/<person>/, pred_2d_folder/<person>/<view>/"}


def _person_cloud_frames(root: Path, layout: str) -> set[int]:
    if layout == "basketball":
        return _frame_numbers((root / "points_ped").glob("*.ply"), r"(\d+)_\d+\.ply")
    return _frame_numbers((root / "points_ped").glob("*/*.ply"), r"(\d+)\.ply")


def _present_frames(root: Path, layout: str) -> set[int]:
    """The frame numbers any per-frame file of the layout names (clouds, 2D poses)."""
    if layout == "basketball":
        return (_person_cloud_frames(root, layout)
                | _frame_numbers((root / "pose_2d_ped").glob("camera_*/*.json"), r"(\d+)_\d+\.json")
                | _frame_numbers((root / "points_pcd_roi").glob("*.pcd"), r"(\d+)\.pcd"))
    return (_person_cloud_frames(root, layout)
            | _frame_numbers((root / "pred_2d_folder").glob("*/*/*.json"), r"(\d+)\.json"))


def person_cloud_frames(root) -> set[int]:
    """The frames with a per-person cloud file of a LiCamPose-layout folder (which persons path a
    folder supports is decided over all its frames, not from whichever frame comes first)."""
    root = Path(root)
    return _person_cloud_frames(root, detect_layout(root))


def licampose_frames(root) -> list[int]:
    """The frame numbers of a LiCamPose-layout folder, in time order (a DatasetError naming the
    folder when it holds none)."""
    root = Path(root)
    layout = detect_layout(root)
    present = _present_frames(root, layout)
    if not present:
        raise DatasetError(f"{root}: no frames found ({_FRAME_SOURCES[layout]})")
    return sorted(present)


def load_basketball(root, frame: int = 0, calibration=None) -> LiCamPoseFrame:
    root = Path(root)
    calib = Path(calibration) if calibration else _find_calibration(root, "BasketBall")
    calibrated = _read_calibration(calib)
    cams = [_camera(c, apply_distortion=False) for c in calibrated]
    keys = [c.name.removeprefix("camera_") for c in cams]       # the calibration's camera numbers
    _check_frame(root, frame, _present_frames(root, "basketball"), _FRAME_SOURCES["basketball"])
    pose_views = sorted(d.name for d in (root / "pose_2d_ped").glob("camera_*") if d.is_dir())
    uncalibrated = [v for v in pose_views if v.removeprefix("camera_") not in keys]
    if uncalibrated:
        raise DatasetError(f"{root / 'pose_2d_ped' / uncalibrated[0]}: 2D poses for a view that {calib} "
                           f"does not calibrate (it has cameras {', '.join(keys)})")
    plys = {pid: p for (t, pid), p in _by_number(root / "points_ped", r"(\d+)_(\d+)\.ply").items() if t == frame}
    poses = [{pid: p for (t, pid), p in _by_number(root / "pose_2d_ped" / f"camera_{key}",
                                                   r"(\d+)_(\d+)\.json").items() if t == frame} for key in keys]
    ids = sorted(set(plys).union(*poses))
    person_points, det = [], []
    for pid in ids:
        person_points.append(read_ply_xyz(plys[pid]) if pid in plys else np.zeros((0, 3)))
        det.append(np.stack([read_pose_json(view[pid]) if pid in view else _missing_det() for view in poses]))
    pcd = _by_one_number(root / "points_pcd_roi", r"(\d+)\.pcd").get(frame)
    intensity = None
    scene = pcd is not None
    if scene:
        cloud = read_pcd(pcd)
        points = cloud[:, :3].astype(np.float64)
        intensity = cloud[:, 3].copy() if cloud.shape[1] > 3 else None
        if len(points) == 0 and any(len(p) for p in person_points):
            # documented fallback (docs/pose.md): an empty scene file beside non-empty person
            # clouds is a failed export, not an empty scene; the persons' clouds stand in for it
            warnings.warn(f"{pcd}: the scene cloud holds no points; using the per-person clouds "
                          "(points_ped/) instead", RuntimeWarning, stacklevel=2)
            scene, intensity = False, None
    if not scene:
        points = np.concatenate(person_points) if person_points else np.zeros((0, 3))
    images = [_by_one_number(root / "images" / "camera" / f"camera_{key}", r"(\d+)\.jpe?g").get(frame) for key in keys]
    return LiCamPoseFrame(
        layout="basketball", index=frame, cameras=cams, points=points, person_ids=np.array(ids, dtype=np.int64),
        person_points=person_points,
        det2d=np.stack(det) if det else np.zeros((0, len(cams), NUM_JOINTS, 3)),
        image_paths=images, intensity=intensity,
        meta={"calibration": str(calib), "scene_cloud": scene,
              "distortion": {key: {"k": [float(c.dist[i]) for i in (0, 1, 4)], "p": [float(c.dist[i]) for i in (2, 3)]}
                             for key, c in zip(keys, calibrated)}})


def load_basketball_sync(root, frame: int = 0) -> LiCamPoseFrame:
    root = Path(root)
    mats = sorted((root / "images").glob("camera_*.txt"), key=lambda p: int(p.stem.split("_")[1]))
    if not mats:
        raise DatasetError(f"{root}/images: no camera_<view>.txt clip matrices")
    view_ids = [int(p.stem.split("_")[1]) for p in mats]
    cams = []
    for p, vid in zip(mats, view_ids):
        try:
            M = np.loadtxt(p)
        except (ValueError, UnicodeDecodeError) as e:
            raise DatasetError(f"{p}: not a 4x4 matrix ({' '.join(str(e).split())[:120]})") from None
        if M.shape != (4, 4):
            raise DatasetError(f"{p}: expected a 4x4 matrix, got shape {M.shape}")
        if not np.isfinite(M).all():
            raise DatasetError(f"{p}: the clip matrix holds NaN or inf")
        try:
            cams.append(camera_from_clip_matrix(M, name=f"view_{vid}"))
        except (ValueError, np.linalg.LinAlgError) as e:
            raise DatasetError(f"{p}: not a camera clip matrix ({' '.join(str(e).split())[:120]})") from None
    _check_frame(root, frame, _present_frames(root, "basketball_sync"), _FRAME_SOURCES["basketball_sync"])
    views_2d = {int(d.name) for d in (root / "pred_2d_folder").glob("*/*") if d.is_dir() and d.name.isdigit()}
    uncalibrated = sorted(views_2d - set(view_ids))
    if uncalibrated:
        raise DatasetError(f"{root / 'pred_2d_folder'}: 2D predictions for view {uncalibrated[0]}, which has no "
                           f"images/camera_{uncalibrated[0]}.txt (views {', '.join(map(str, view_ids))})")
    cloud_dirs = _by_one_number(root / "points_ped", r"(\d+)", dirs=True)
    pose_dirs = _by_one_number(root / "pred_2d_folder", r"(\d+)", dirs=True)
    label_dirs = _by_one_number(root / "joints", r"(\d+)", dirs=True)
    ids = sorted(set(cloud_dirs) | set(pose_dirs))
    person_points, det, joints = [], [], []
    for pid in ids:
        ply = _by_one_number(cloud_dirs[pid], r"(\d+)\.ply").get(frame) if pid in cloud_dirs else None
        person_points.append(read_ply_xyz(ply) if ply is not None else np.zeros((0, 3)))
        view_dirs = _by_one_number(pose_dirs[pid], r"(\d+)", dirs=True) if pid in pose_dirs else {}
        views = []
        for vid in view_ids:
            js = _by_one_number(view_dirs[vid], r"(\d+)\.json").get(frame) if vid in view_dirs else None
            views.append(read_pose_json(js) if js is not None else _missing_det())
        det.append(np.stack(views))
        jt = _by_one_number(label_dirs[pid], r"joints_(\d+)\.txt").get(frame) if pid in label_dirs else None
        if jt is not None:
            try:
                j = np.loadtxt(jt, ndmin=2)
            except (ValueError, UnicodeDecodeError) as e:
                raise DatasetError(f"{jt}: not rows of x y z ({' '.join(str(e).split())[:120]})") from None
            if j.shape != (NUM_JOINTS, 3):
                raise DatasetError(f"{jt}: expected 15 rows of x y z, got {j.shape}")
            j = j[:, [0, 2, 1]]
            j[NECK] = neck_from_shoulders(j)
            joints.append(j)
        else:
            joints.append(np.full((NUM_JOINTS, 3), np.nan))
    have_labels = any(np.isfinite(j).any() for j in joints)
    image_dirs = _by_one_number(root / "images", r"(\d+)", dirs=True)
    images = [_by_one_number(image_dirs[v], r"camera_(\d+)\.jpe?g").get(frame) if v in image_dirs else None
              for v in view_ids]
    return LiCamPoseFrame(
        layout="basketball_sync", index=frame, cameras=cams,
        points=np.concatenate(person_points) if person_points else np.zeros((0, 3)),
        person_ids=np.array(ids, dtype=np.int64), person_points=person_points,
        det2d=np.stack(det) if det else np.zeros((0, len(cams), NUM_JOINTS, 3)),
        joints15=np.stack(joints) if have_labels else None,
        image_paths=images, meta={"views": view_ids, "scene_cloud": False})


def load_licampose(root, frame: int = 0, calibration=None) -> LiCamPoseFrame:
    """Load one frame of a LiCamPose-layout folder (layout detected automatically)."""
    layout = detect_layout(root)
    if layout == "basketball":
        return load_basketball(root, frame, calibration)
    return load_basketball_sync(root, frame)
