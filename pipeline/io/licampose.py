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

import copy
import json
import os
import re
import warnings
from dataclasses import dataclass, field
from functools import cached_property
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


def _by_frame(files: dict[tuple[int, int], Path]) -> dict[int, dict[int, Path]]:
    """{(frame, person): path} -> {frame: {person: path}}."""
    out: dict[int, dict[int, Path]] = {}
    for (t, pid), p in files.items():
        out.setdefault(t, {})[pid] = p
    return out


class LiCamPoseFolder:
    """One LiCamPose-layout folder (a sequence) with each of its folders listed once: its frames,
    the frames with per-person clouds, and any frame loaded by dictionary lookups. Loading frame
    after frame through load_licampose lists every folder again each time (tens of ms per
    10,000-file folder, so seconds a frame on a long, crowded capture); the commands that iterate
    a sequence's frames hold one of these instead. A snapshot of the listing when first needed:
    files added afterwards are not seen (make a new one)."""

    def __init__(self, root, calibration=None):
        self.root = Path(root)
        self.layout = detect_layout(self.root)
        if calibration is not None and self.layout == "basketball_sync":
            raise DatasetError(f"{self.root}: a BasketBallSync folder is calibrated by its images/camera_<view>.txt "
                               f"clip matrices; --calibration ({calibration}) is for the BasketBall layout")
        self._calibration = calibration

    # --- the listings, each made once ---------------------------------------------------------
    @cached_property
    def _clouds(self) -> dict:
        """basketball {frame: {person: ply}}; basketball_sync {person: {frame: ply}}."""
        if self.layout == "basketball":
            return _by_frame(_by_number(self.root / "points_ped", r"(\d+)_(\d+)\.ply"))
        return {pid: _by_one_number(d, r"(\d+)\.ply")
                for pid, d in _by_one_number(self.root / "points_ped", r"(\d+)", dirs=True).items()}

    @cached_property
    def _poses(self) -> dict:
        """basketball {view key: {frame: {person: json}}}; basketball_sync {person: {view: {frame: json}}}."""
        if self.layout == "basketball":
            views = sorted(d for d in (self.root / "pose_2d_ped").glob("camera_*") if d.is_dir())
            return {d.name.removeprefix("camera_"): _by_frame(_by_number(d, r"(\d+)_(\d+)\.json")) for d in views}
        return {pid: {vid: _by_one_number(v, r"(\d+)\.json") for vid, v in _by_one_number(d, r"(\d+)", dirs=True).items()}
                for pid, d in _by_one_number(self.root / "pred_2d_folder", r"(\d+)", dirs=True).items()}

    @cached_property
    def _scenes(self) -> dict[int, Path]:
        """basketball {frame: pcd} (BasketBallSync has no scene clouds)."""
        if self.layout == "basketball":
            return _by_one_number(self.root / "points_pcd_roi", r"(\d+)\.pcd")
        return {}

    @cached_property
    def _labels(self) -> dict[int, dict[int, Path]]:
        """basketball_sync {person: {frame: joints txt}}."""
        if self.layout == "basketball":
            return {}
        return {pid: _by_one_number(d, r"joints_(\d+)\.txt")
                for pid, d in _by_one_number(self.root / "joints", r"(\d+)", dirs=True).items()}

    @cached_property
    def _images(self) -> dict:
        """{view key (basketball) / view number (basketball_sync): {frame: image}}."""
        if self.layout == "basketball":
            return {d.name.removeprefix("camera_"): _by_one_number(d, r"(\d+)\.jpe?g")
                    for d in (self.root / "images" / "camera").glob("camera_*") if d.is_dir()}
        return {v: _by_one_number(d, r"camera_(\d+)\.jpe?g")
                for v, d in _by_one_number(self.root / "images", r"(\d+)", dirs=True).items()}

    # --- frames ---------------------------------------------------------------------------------
    @cached_property
    def person_cloud_frames(self) -> set[int]:
        """The frames with a per-person cloud file."""
        if self.layout == "basketball":
            return set(self._clouds)
        return {t for frames in self._clouds.values() for t in frames}

    @cached_property
    def frames(self) -> list[int]:
        """The frame numbers any per-frame file names (clouds, 2D poses), in time order; a
        DatasetError naming the folder when it holds none."""
        present = set(self.person_cloud_frames)
        if self.layout == "basketball":
            present |= {t for frames in self._poses.values() for t in frames} | set(self._scenes)
        else:
            present |= {t for views in self._poses.values() for frames in views.values() for t in frames}
        if not present:
            raise DatasetError(f"{self.root}: no frames found ({_FRAME_SOURCES[self.layout]})")
        return sorted(present)

    @cached_property
    def _frame_set(self) -> frozenset[int]:
        return frozenset(self.frames)

    def _check_frame(self, frame: int):
        """DatasetError unless `frame` is one of the frames found in the folder."""
        present = self.frames
        if frame not in self._frame_set:
            raise DatasetError(f"{self.root}: frame {frame} not found ({len(present)} frames, {present[0]} to "
                               f"{present[-1]}, in {_FRAME_SOURCES[self.layout]})")

    # --- cameras --------------------------------------------------------------------------------
    @cached_property
    def _calibrated(self) -> tuple[Path, list]:
        """basketball: (calibration.json, its cameras as read)."""
        calib = Path(self._calibration) if self._calibration else _find_calibration(self.root, "BasketBall")
        if not calib.exists():
            raise DatasetError(f"{calib}: calibration file not found")
        if not calib.is_file():
            raise DatasetError(f"{calib}: is a folder, expected a calibration.json file")
        return calib, _read_calibration(calib)

    @cached_property
    def _cameras(self) -> list[Camera]:
        if self.layout == "basketball":
            return [_camera(c, apply_distortion=False) for c in self._calibrated[1]]
        return [cam for _, cam in self._clip_cameras]

    @cached_property
    def _clip_matrix_files(self) -> dict[int, Path]:
        """basketball_sync: {view: images/camera_<view>.txt} (camera_1_old.txt is no view's)."""
        return _by_one_number(self.root / "images", r"camera_(\d+)\.txt")

    @cached_property
    def _clip_cameras(self) -> list[tuple[int, Camera]]:
        """basketball_sync: [(view number, camera)] from images/camera_<view>.txt, by view."""
        mats = self._clip_matrix_files
        if not mats:
            raise DatasetError(f"{self.root}/images: no camera_<view>.txt clip matrices")
        cams = []
        for vid, p in sorted(mats.items()):
            try:
                M = np.loadtxt(p)
            except (ValueError, UnicodeDecodeError) as e:
                raise DatasetError(f"{p}: not a 4x4 matrix ({' '.join(str(e).split())[:120]})") from None
            if M.shape != (4, 4):
                raise DatasetError(f"{p}: expected a 4x4 matrix, got shape {M.shape}")
            if not np.isfinite(M).all():
                raise DatasetError(f"{p}: the clip matrix holds NaN or inf")
            try:
                cams.append((vid, camera_from_clip_matrix(M, name=f"view_{vid}")))
            except (ValueError, np.linalg.LinAlgError) as e:
                raise DatasetError(f"{p}: not a camera clip matrix ({' '.join(str(e).split())[:120]})") from None
        return cams

    def cameras(self) -> list[Camera]:
        """The folder's cameras (copies: a caller may change its frame's cameras)."""
        return copy.deepcopy(self._cameras)

    def _view_keys(self) -> list:
        """basketball: the calibration's camera numbers (str); basketball_sync: the view numbers."""
        if self.layout == "basketball":
            return [c.name.removeprefix("camera_") for c in self._cameras]
        return [vid for vid, _ in self._clip_cameras]

    def _check_views(self):
        """DatasetError when 2D poses are given for a view that has no camera."""
        keys = self._view_keys()
        if self.layout == "basketball":   # a view folder holding no pose is no evidence of a view
            uncalibrated = [v for v in sorted(self._poses) if v not in keys and self._poses[v]]
            if uncalibrated:
                raise DatasetError(f"{self.root / 'pose_2d_ped' / ('camera_' + uncalibrated[0])}: 2D poses for a view "
                                   f"that {self._calibrated[0]} does not calibrate (it has cameras {', '.join(keys)})")
        else:
            uncalibrated = sorted({vid for views in self._poses.values() for vid, files in views.items() if files}
                                  - set(keys))
            if uncalibrated:
                raise DatasetError(f"{self.root / 'pred_2d_folder'}: 2D predictions for view {uncalibrated[0]}, which "
                                   f"has no images/camera_{uncalibrated[0]}.txt (views {', '.join(map(str, keys))})")

    # --- one frame ------------------------------------------------------------------------------
    def _person_clouds(self, frame: int) -> dict[int, Path]:
        if self.layout == "basketball":
            return self._clouds.get(frame, {})
        return {pid: files[frame] for pid, files in self._clouds.items() if frame in files}

    def points(self, frame: int, person_points=None) -> tuple[np.ndarray, np.ndarray | None, bool]:
        """(points, intensity or None, scene_cloud) of a frame: its scene cloud when it has one,
        else every person's cloud. `person_points`: the frame's person clouds when already read
        (else read only when needed)."""
        pcd = self._scenes.get(frame)
        cloud = read_pcd(pcd) if pcd is not None else None
        if cloud is not None and not len(cloud):
            if person_points is None:
                person_points = self._read_person_clouds(frame)
            if any(len(p) for p in person_points):
                # documented fallback (docs/pose.md): an empty scene file beside non-empty person
                # clouds is a failed export, not an empty scene; the persons' clouds stand in for it
                warnings.warn(f"{pcd}: the scene cloud holds no points; using the per-person clouds "
                              "(points_ped/) instead", RuntimeWarning, stacklevel=3)
                cloud = None
        if cloud is not None:
            return cloud[:, :3].astype(np.float64), cloud[:, 3].copy() if cloud.shape[1] > 3 else None, True
        if person_points is None:
            person_points = self._read_person_clouds(frame)
        return (np.concatenate(person_points) if person_points else np.zeros((0, 3))), None, False

    def _read_person_clouds(self, frame: int) -> list[np.ndarray]:
        return [read_ply_xyz(p) for _, p in sorted(self._person_clouds(frame).items())]

    def load(self, frame: int = 0) -> LiCamPoseFrame:
        """Frame `frame` (a DatasetError naming the folder when it does not hold it)."""
        cams = self.cameras()
        self._check_frame(frame)
        self._check_views()
        keys = self._view_keys()
        if self.layout == "basketball":
            return self._load_basketball(frame, cams, keys)
        return self._load_basketball_sync(frame, cams, keys)

    def _load_basketball(self, frame: int, cams: list[Camera], keys: list[str]) -> LiCamPoseFrame:
        plys = self._person_clouds(frame)
        poses = [self._poses.get(key, {}).get(frame, {}) for key in keys]
        ids = sorted(set(plys).union(*poses))
        person_points, det = [], []
        for pid in ids:
            person_points.append(read_ply_xyz(plys[pid]) if pid in plys else np.zeros((0, 3)))
            det.append(np.stack([read_pose_json(view[pid]) if pid in view else _missing_det() for view in poses]))
        points, intensity, scene = self.points(frame, [p for pid, p in zip(ids, person_points) if pid in plys])
        images = [self._images.get(key, {}).get(frame) for key in keys]
        calib, calibrated = self._calibrated
        return LiCamPoseFrame(
            layout="basketball", index=frame, cameras=cams, points=points, person_ids=np.array(ids, dtype=np.int64),
            person_points=person_points,
            det2d=np.stack(det) if det else np.zeros((0, len(cams), NUM_JOINTS, 3)),
            image_paths=images, intensity=intensity,
            meta={"calibration": str(calib), "scene_cloud": scene,
                  "distortion": {key: {"k": [float(c.dist[i]) for i in (0, 1, 4)], "p": [float(c.dist[i]) for i in (2, 3)]}
                                 for key, c in zip(keys, calibrated)}})

    def _sync_persons(self, frame: int) -> list[int]:
        """The persons of a BasketBallSync frame: those with a cloud, a 2D pose in some view or a
        3D label for it (a person folder lists a person, not every frame's)."""
        return sorted({pid for pid, files in self._clouds.items() if frame in files}
                      | {pid for pid, views in self._poses.items() if any(frame in files for files in views.values())}
                      | {pid for pid, files in self._labels.items() if frame in files})

    def frame_files(self, frame: int) -> list[Path]:
        """Every file a load of `frame` reads (clouds, 2D poses, scene cloud, images, labels, and
        the calibration): what a result computed from the frame depends on."""
        images = [by_frame[frame] for by_frame in self._images.values() if frame in by_frame]
        if self.layout == "basketball":
            files = [*self._person_clouds(frame).values(),
                     *(p for views in self._poses.values() for p in views.get(frame, {}).values()),
                     *([self._scenes[frame]] if frame in self._scenes else []), *images, self._calibrated[0]]
        else:
            files = [*self._person_clouds(frame).values(),
                     *(by_frame[frame] for views in self._poses.values() for by_frame in views.values()
                       if frame in by_frame),
                     *(by_frame[frame] for by_frame in self._labels.values() if frame in by_frame),
                     *images, *self._clip_matrix_files.values()]
        return sorted(set(files))

    def _load_basketball_sync(self, frame: int, cams: list[Camera], view_ids: list[int]) -> LiCamPoseFrame:
        ids = self._sync_persons(frame)
        person_points, det, joints = [], [], []
        for pid in ids:
            ply = self._clouds.get(pid, {}).get(frame)
            person_points.append(read_ply_xyz(ply) if ply is not None else np.zeros((0, 3)))
            views = self._poses.get(pid, {})
            det.append(np.stack([read_pose_json(views[vid][frame]) if frame in views.get(vid, {}) else _missing_det()
                                 for vid in view_ids]))
            jt = self._labels.get(pid, {}).get(frame)
            joints.append(_read_joints(jt) if jt is not None else np.full((NUM_JOINTS, 3), np.nan))
        have_labels = any(np.isfinite(j).any() for j in joints)
        images = [self._images.get(v, {}).get(frame) for v in view_ids]
        return LiCamPoseFrame(
            layout="basketball_sync", index=frame, cameras=cams,
            points=np.concatenate(person_points) if person_points else np.zeros((0, 3)),
            person_ids=np.array(ids, dtype=np.int64), person_points=person_points,
            det2d=np.stack(det) if det else np.zeros((0, len(cams), NUM_JOINTS, 3)),
            joints15=np.stack(joints) if have_labels else None,
            image_paths=images, meta={"views": view_ids, "scene_cloud": False})


def _read_joints(path: Path) -> np.ndarray:
    """A BasketBallSync joints_<t>.txt: 15 rows of Unity x y z -> (15, 3) in (x, z, y), the neck
    the shoulder midpoint."""
    try:
        j = np.loadtxt(path, ndmin=2)
    except (ValueError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not rows of x y z ({' '.join(str(e).split())[:120]})") from None
    if j.shape != (NUM_JOINTS, 3):
        raise DatasetError(f"{path}: expected 15 rows of x y z, got {j.shape}")
    j = j[:, [0, 2, 1]]
    j[NECK] = neck_from_shoulders(j)
    return j


def person_cloud_frames(root) -> set[int]:
    """The frames with a per-person cloud file of a LiCamPose-layout folder (which persons path a
    folder supports is decided over all its frames, not from whichever frame comes first)."""
    return LiCamPoseFolder(root).person_cloud_frames


def licampose_frames(root) -> list[int]:
    """The frame numbers of a LiCamPose-layout folder, in time order (a DatasetError naming the
    folder when it holds none)."""
    return LiCamPoseFolder(root).frames


def load_licampose(root, frame: int = 0, calibration=None) -> LiCamPoseFrame:
    """Load one frame of a LiCamPose-layout folder (layout detected automatically); to read a
    sequence frame after frame, hold one LiCamPoseFolder (it lists the folders once)."""
    return LiCamPoseFolder(root, calibration).load(frame)
