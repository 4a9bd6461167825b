"""The one reader API for datasets written by the simulator (and by the importers).

    ds = SimDataset("data/sim/train")
    frame = ds.frame(0)                 # points, cameras, 2D detections, and (labels=True) 3D labels
    for sample in ds.persons():         # per-person samples for the pose network
        ...

`labels=False` never reads a label: not the 3D joints, boxes or per-point person/part ids, and not
the grouping of 2D detections by true person either (persons.parquet and views.parquet are not
opened, frames.num_people is not read). What such a frame offers is what a real capture offers:
points, cameras, images and every view's unordered 2D detections (`Frame.detections`, from
detections.parquet); linking them to persons is pipeline.adapt.association's task. A copy of a
dataset with those files and columns deleted therefore reads identically with labels=False.
"""
from __future__ import annotations

import io
import json
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sim.errors import UserError
from sim.geometry import Camera
from sim.shards import CHECKSUMS, SCHEMA_VERSION, TABLES, meta_digest, schema_problem, shard_name


class DatasetError(UserError):
    """A missing, corrupt or incompatible dataset file, named in the message."""


@dataclass
class LidarInfo:
    name: str
    pose: np.ndarray  # 4x4 sensor -> world
    model: dict = field(default_factory=dict)


@dataclass
class Rig:
    cameras: list[Camera]
    lidars: list[LidarInfo]
    image_scale: float = 1.0  # stored images are this fraction of the calibrated resolution

    def to_dict(self) -> dict:
        return {"cameras": [c.to_dict() for c in self.cameras],
                "lidars": [{"name": l.name, "pose": np.asarray(l.pose).tolist(), "model": l.model}
                           for l in self.lidars],
                "image_scale": self.image_scale}

    @classmethod
    def from_dict(cls, d: dict) -> "Rig":
        return cls(cameras=[Camera.from_dict(c) for c in d["cameras"]],
                   lidars=[LidarInfo(l["name"], np.asarray(l["pose"], dtype=np.float64), l.get("model", {}))
                           for l in d["lidars"]],
                   image_scale=float(d.get("image_scale", 1.0)))


@dataclass
class Frame:
    index: int
    time: float
    points: np.ndarray            # (N, 3) float32 world
    point_lidar: np.ndarray       # (N,) int16
    point_intensity: np.ndarray   # (N,) float32
    cameras: list[Camera]
    # the persons, and their 2D detections grouped by true person: labels, None with labels=False
    person_ids: np.ndarray | None        # (P,) int64 track ids
    det2d: np.ndarray | None             # (P, V, 15, 3) [u, v, score]; NaN and score 0 where missed
    # every view's 2D detections as an unordered list (D_v, 15, 3) (no person ids; misses, left/right
    # swaps and false positives as the simulator made them); None for datasets written without them
    detections: list | None = None
    # 3D labels: None when read with labels=False
    point_person: np.ndarray | None = None   # (N,) int32, -1 background
    point_part: np.ndarray | None = None     # (N,) int16, -1 background
    joints15: np.ndarray | None = None       # (P, 15, 3)
    coco17: np.ndarray | None = None         # (P, 17, 3)
    boxes: np.ndarray | None = None          # (P, 7) cx, cy, cz, l, w, h, yaw
    joints2d: np.ndarray | None = None       # (P, V, 15, 2) projections of joints15 (with distortion)
    in_image: np.ndarray | None = None       # (P, V, 15) bool
    visible: np.ndarray | None = None        # (P, V, 15) bool: in image and not occluded
    actions: list[str] | None = None
    _images: object = None                   # callable returning decoded images

    def images(self) -> list[np.ndarray]:
        """Decoded RGB images (H, W, 3) uint8 per view, at the dataset's image scale."""
        if self._images is None:
            raise DatasetError("this dataset was written without images (render.enabled=false)")
        return self._images()


_LABEL_COLS = {"points": ["person", "part"], "frames": ["num_people"]}
_LABEL_TABLES = ("persons", "views")     # every row is a true person (or person-view)
_OPTIONAL_TABLES = ("detections",)      # absent in datasets written before it existed
_BOX_COLUMNS = ("box_cx", "box_cy", "box_cz", "box_l", "box_w", "box_h", "box_yaw")


def _fixed_to_numpy(col: pa.ChunkedArray, shape: tuple) -> np.ndarray:
    arr = col.combine_chunks()
    flat = arr.flatten().to_numpy(zero_copy_only=False)
    return flat.reshape((len(arr),) + shape)


def rig_settings(meta) -> dict:
    """meta.json's config.rig: the settings a dataset's rig was simulated with (name, bounds of the
    capture area, nodes); {} when the meta does not say (a test's stand-in, an imported capture).
    The one reader of that key: the rig's name, the detector's search area and the report's
    layouts all come from here."""
    cfg = meta.get("config") if isinstance(meta, dict) else None
    rig = cfg.get("rig") if isinstance(cfg, dict) else None
    return rig if isinstance(rig, dict) else {}


def rig_name_of(meta: dict) -> str | None:
    """The name of the rig a dataset was simulated with (meta.json's config.rig.name), None when
    the meta does not say: metrics and reports name the rig they were measured on from it."""
    name = rig_settings(meta).get("name")
    return str(name) if name is not None else None


def read_meta(meta_path: Path) -> tuple[dict, Rig]:
    """meta.json of a dataset, checked: JSON text, its own digest (when recorded), schema version,
    the keys a reader needs and the rig calibration. Any problem is a DatasetError naming the file."""
    meta_path = Path(meta_path)
    if not meta_path.is_file():
        raise DatasetError(f"{meta_path}: not found (not a dataset directory, or generation never started)")
    try:
        text = meta_path.read_bytes().decode("utf-8")
        meta = json.loads(text)
    except OSError as e:
        raise DatasetError(f"{meta_path}: unreadable ({e.strerror})") from None
    except UnicodeDecodeError:
        raise DatasetError(f"{meta_path}: not UTF-8 text (a binary or damaged file)") from None
    except json.JSONDecodeError as e:
        raise DatasetError(f"{meta_path}: corrupt JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
    if "meta_sha256" in meta and meta["meta_sha256"] != meta_digest(meta):
        raise DatasetError(f"{meta_path}: content does not match its meta_sha256 (the file was changed or damaged)")
    version = meta.get("schema_version")
    if version != SCHEMA_VERSION:
        raise DatasetError(f"{meta_path}: schema_version {version} is not supported (expected {SCHEMA_VERSION})")
    for key in ("rig", "num_frames", "shard_frames"):
        if key not in meta:
            raise DatasetError(f"{meta_path}: missing key {key!r}")
    for key, least in (("num_frames", 0), ("shard_frames", 1)):
        if isinstance(meta[key], bool) or not isinstance(meta[key], int) or meta[key] < least:
            raise DatasetError(f"{meta_path}: {key}: expected an integer >= {least}, got {meta[key]!r}")
    try:
        rig = Rig.from_dict(meta["rig"])
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        raise DatasetError(f"{meta_path}: rig: malformed calibration ({type(e).__name__}: "
                           f"{' '.join(str(e).split())})") from None
    problem = rig_problem(rig)
    if problem:
        raise DatasetError(f"{meta_path}: {problem}")
    return meta, rig


def rig_problem(rig: Rig) -> str | None:
    """What makes a rig's calibration unusable, naming its key (`rig.cameras[1].K: holds NaN or
    infinite values`), or None. Checked on open: a NaN in a camera would pass every reader and
    surface as an SVD failure deep inside triangulation, or as silently wrong projections."""
    from sim.config import check_rotation

    for c, cam in enumerate(rig.cameras):
        key = f"rig.cameras[{c}]"
        for name in ("K", "R", "t", "dist"):
            if not np.all(np.isfinite(getattr(cam, name))):
                return f"{key}.{name}: holds NaN or infinite values"
        if cam.width <= 0 or cam.height <= 0:
            return f"{key}: image size {cam.width}x{cam.height}: expected positive width and height"
        if not (cam.K[0, 0] > 0 and cam.K[1, 1] > 0):
            return f"{key}.K: focal lengths {cam.K[0, 0]:g}, {cam.K[1, 1]:g}: expected positive"
        try:
            check_rotation(cam.R, f"{key}.R")
        except ValueError as e:
            return str(e)
    for n, lidar in enumerate(rig.lidars):
        pose = np.asarray(lidar.pose)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            return f"rig.lidars[{n}].pose: expected a finite 4x4 matrix"
    return None


def _check_frame_order(path: Path, frames: np.ndarray, lo: int, hi: int) -> None:
    """Frames are read by slicing the rows of a table sorted by frame: rows out of order, or of a
    frame outside the shard's lo..hi-1, would be given to the wrong frame or to none (a table
    rewritten by hand, e.g. one's own detections in a shard column), so they are refused."""
    unsorted = bool(len(frames)) and bool(np.any(np.diff(frames) < 0))
    if len(frames) and (unsorted or frames[0] < lo or frames[-1] >= hi):
        what = ("rows not sorted by frame" if unsorted else
                f"rows of frame {frames[0] if frames[0] < lo else frames[-1]}, outside this shard's frames {lo}-{hi - 1}")
        raise DatasetError(f"{path}: {what} (the reader slices each frame's rows; sort the table by frame "
                           "and keep each frame in its shard)")


def _frame_rows(table: pa.Table, frames: np.ndarray, frame: int) -> pa.Table:
    """The rows of `frame` of a table whose `frames` column is sorted (checked on load)."""
    lo, hi = np.searchsorted(frames, frame, "left"), np.searchsorted(frames, frame, "right")
    return table.slice(int(lo), int(hi - lo))


class SimDataset:
    """Read a dataset directory: meta.json + complete shard directories.

    `verify=True` checks every file against the sha256 recorded in meta.json (and each table's
    schema) on open, and raises a DatasetError naming the first bad file (`python -m sim.verify
    DIR` lists them all). Without it, every read still checks Parquet page checksums and the
    schema of what it reads, and names the file in any error."""

    def __init__(self, root, cache_shards: int = 2, verify: bool = False):
        self.root = Path(root)
        self.meta, self.rig = read_meta(self.root / "meta.json")
        self.num_frames = int(self.meta["num_frames"])
        self.shard_frames = int(self.meta["shard_frames"])
        self._cache: OrderedDict[int, dict] = OrderedDict()
        self._cache_size = cache_shards
        self._warned: set = set()     # shards whose non-finite points were said
        if "checksums" not in self.meta and not verify:
            import warnings

            # the writer lists the checksums last, once every shard is there
            warnings.warn(f"{self.root}: an unfinished dataset (meta.json records no checksums): frames "
                          "of shards not written yet raise; rerun the generator with the same config "
                          "to complete it", RuntimeWarning, stacklevel=2)
        if verify:
            from sim.verify import verify_dataset

            problems = verify_dataset(self.root)
            if problems:
                more = f" (and {len(problems) - 1} more; python -m sim.verify {self.root})" if len(problems) > 1 else ""
                raise DatasetError(problems[0] + more)

    def __len__(self) -> int:
        return self.num_frames

    @property
    def num_views(self) -> int:
        return len(self.rig.cameras)

    @property
    def rig_name(self) -> str | None:
        return rig_name_of(self.meta)

    # --- shard loading ------------------------------------------------------------------------
    @staticmethod
    def _columns(path: Path, drop) -> list[str]:
        """The column names of a table file except `drop`, read from its footer (errors name it)."""
        try:
            names = pq.read_schema(path).names
        except FileNotFoundError:
            raise DatasetError(f"{path}: missing (incomplete dataset; rerun the generator to resume)") from None
        except (pa.ArrowException, OSError) as e:
            raise DatasetError(f"{path}: corrupt Parquet file ({' '.join(str(e).split())[:200]})") from None
        return [c for c in names if c not in drop]

    def _read(self, path: Path, columns=None) -> pa.Table:
        try:
            table = pq.read_table(path, columns=columns, page_checksum_verification=True)
        except FileNotFoundError:
            raise DatasetError(f"{path}: missing (incomplete dataset; rerun the generator to resume)") from None
        except (pa.ArrowException, OSError) as e:
            raise DatasetError(f"{path}: corrupt Parquet file ({' '.join(str(e).split())[:200]})") from None
        meta = table.schema.metadata or {}
        if meta.get(b"licam.schema_version", b"").decode() != str(SCHEMA_VERSION):
            raise DatasetError(f"{path}: schema version mismatch")
        problem = schema_problem(path.stem, table.schema, columns) if path.stem in TABLES else None
        if problem:
            raise DatasetError(f"{path}: {problem}")
        return table

    def _shard_frames(self, index: int) -> tuple[int, int]:
        """The frames lo..hi-1 of shard `index`."""
        lo = index * self.shard_frames
        return lo, min(self.num_frames, lo + self.shard_frames)

    def _shard(self, index: int, labels: bool) -> dict:
        key = (index, labels)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        d = self.root / shard_name(index)
        lo, hi = self._shard_frames(index)
        if not d.is_dir():
            raise DatasetError(f"{d}: shard missing (frames {lo}-{hi - 1}); "
                               "rerun the generator with the same config to resume")
        tables = {}
        for name in TABLES:
            if name == "images" or (not labels and name in _LABEL_TABLES):
                continue  # images: read lazily; label tables: never opened without labels
            if name in _OPTIONAL_TABLES and not (d / f"{name}.parquet").exists():
                if self._lists_file(d, f"{name}.parquet"):   # written with it and lost since: not an old dataset
                    raise DatasetError(f"{d / name}.parquet: missing (the dataset's checksums list it); rerun the "
                                       "generator with the same config to repair the shard")
                continue
            cols = None
            if not labels and name in _LABEL_COLS:
                cols = self._columns(d / f"{name}.parquet", _LABEL_COLS[name])
            tables[name] = self._read(d / f"{name}.parquet", columns=cols)
        offsets = {n: t.column("frame").to_numpy() for n, t in tables.items()}
        for name, frames in offsets.items():
            _check_frame_order(d / f"{name}.parquet", frames, lo, hi)
        shard = {"dir": d, "tables": tables, "offsets": offsets}
        self._cache[key] = shard
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return shard

    def _lists_file(self, d: Path, name: str) -> bool:
        """Whether meta.json's checksums (or, before they are written, the shard's manifest) list
        `name` of shard folder `d`."""
        recorded = self.meta.get("checksums")
        if isinstance(recorded, dict):
            return f"{d.name}/{name}" in recorded
        try:
            manifest = json.loads((d / CHECKSUMS).read_text())
        except (OSError, ValueError):
            return False
        return isinstance(manifest, dict) and name in manifest

    @staticmethod
    def _rows(shard: dict, name: str, frame: int) -> pa.Table:
        return _frame_rows(shard["tables"][name], shard["offsets"][name], frame)

    # --- public API ----------------------------------------------------------------------------
    def frame(self, i: int, labels: bool = True) -> Frame:
        if not 0 <= i < self.num_frames:
            raise IndexError(f"frame {i} out of range (dataset has {self.num_frames} frames)")
        shard = self._shard(i // self.shard_frames, labels)
        fr = self._rows(shard, "frames", i)
        if fr.num_rows != 1:
            raise DatasetError(f"{shard['dir']}: frame {i} missing from frames.parquet")
        pts = self._rows(shard, "points", i)
        stated = fr.column("num_points")[0].as_py()
        if pts.num_rows != stated:   # rows lost from (or added to) points.parquet: not an empty scene
            raise DatasetError(f"{shard['dir']}/points.parquet: frame {i} has {pts.num_rows} points, "
                               f"frames.parquet says {stated}")
        V = self.num_views
        person_ids = det2d = None
        if labels:
            per = self._rows(shard, "persons", i)
            views = self._rows(shard, "views", i)
            person_ids = per.column("person").to_numpy().astype(np.int64)
            P = len(person_ids)
            if P != fr.column("num_people")[0].as_py():
                raise DatasetError(f"{shard['dir']}/persons.parquet: frame {i} has {P} persons, frames.parquet "
                                   f"says {fr.column('num_people')[0].as_py()}")
            if views.num_rows != P * V:
                raise DatasetError(f"{shard['dir']}/views.parquet: frame {i} has {views.num_rows} rows, expected {P * V}")
            # rows are sliced into (person, view) in the order persons.parquet lists the persons:
            # a table rewritten in another order (one's own det2d) would pair views wrongly
            if not (np.array_equal(views.column("person").to_numpy(), np.repeat(person_ids, V))
                    and np.array_equal(views.column("view").to_numpy(), np.tile(np.arange(V), P))):
                raise DatasetError(f"{shard['dir']}/views.parquet: frame {i}: rows not in (person, view) order "
                                   "(each person of persons.parquet in its order, views 0..V-1); sort the table so")
            for c in _BOX_COLUMNS:
                bad = ~np.isfinite(per.column(c).to_numpy())
                if bad.any():
                    raise DatasetError(f"{shard['dir']}/persons.parquet: frame {i} person "
                                       f"{person_ids[np.argmax(bad)]}: {c} is not finite")
            det2d = _fixed_to_numpy(views.column("det2d"), (15, 3)).reshape(P, V, 15, 3)
        detections = None
        if "detections" in shard["tables"]:
            rows = self._rows(shard, "detections", i)   # sorted by (view, index)
            view = rows.column("view").to_numpy()
            if len(view) and not (0 <= view.min() and view.max() < V):
                raise DatasetError(f"{shard['dir']}/detections.parquet: frame {i}: view "
                                   f"{view.min() if view.min() < 0 else view.max()} of a rig with {V} cameras")
            dets = _fixed_to_numpy(rows.column("det2d"), (15, 3)) if rows.num_rows else np.zeros((0, 15, 3), np.float32)
            detections = [dets[view == v] for v in range(V)]
        xyz = np.stack([pts.column(c).to_numpy() for c in ("x", "y", "z")], axis=1).astype(np.float32)
        lidar = pts.column("lidar").to_numpy()
        if len(lidar) and not (0 <= lidar.min() and lidar.max() < len(self.rig.lidars)):
            raise DatasetError(f"{shard['dir']}/points.parquet: frame {i}: points of LiDAR "
                               f"{lidar.min() if lidar.min() < 0 else lidar.max()}, the rig in meta.json "
                               f"lists {len(self.rig.lidars)}")
        cut = lambda a: a   # noqa: E731
        if not np.isfinite(xyz).all():   # the simulator writes none; an edited or imported shard may
            keep = np.isfinite(xyz).all(1)   # (the row mask only here: it costs ~0.6 ms a frame)
            cut = lambda a: a[keep]   # noqa: E731
            if shard["dir"] not in self._warned:
                import warnings

                self._warned.add(shard["dir"])
                warnings.warn(f"{shard['dir']}/points.parquet: frame {i}: dropped {int((~keep).sum())} of {len(keep)} "
                              "points with non-finite coordinates (said once a shard)", RuntimeWarning, stacklevel=2)
        f = Frame(index=i, time=float(fr.column("time")[0].as_py()), points=cut(xyz),
                  point_lidar=cut(lidar), point_intensity=cut(pts.column("intensity").to_numpy()),
                  cameras=self.rig.cameras, person_ids=person_ids, det2d=det2d, detections=detections)
        if labels:
            f.point_person = cut(pts.column("person").to_numpy())
            f.point_part = cut(pts.column("part").to_numpy())
            f.joints15 = _fixed_to_numpy(per.column("joints15"), (15, 3))
            f.coco17 = _fixed_to_numpy(per.column("coco17"), (17, 3))
            f.boxes = np.stack([per.column(c).to_numpy() for c in _BOX_COLUMNS], axis=1)
            f.joints2d = _fixed_to_numpy(views.column("joints2d"), (15, 2)).reshape(P, V, 15, 2)
            f.in_image = _fixed_to_numpy(views.column("in_image"), (15,)).reshape(P, V, 15)
            f.visible = _fixed_to_numpy(views.column("visible"), (15,)).reshape(P, V, 15)
            f.actions = per.column("action").to_pylist()
        if self.meta.get("images", False):
            f._images = lambda: self.images(i)
        return f

    def images(self, i: int, depth: bool = False) -> list[np.ndarray]:
        """Decoded RGB images (or depth in metres with depth=True) of frame i, one per view."""
        from PIL import Image

        d = self.root / shard_name(i // self.shard_frames)
        table = self._read(d / "images.parquet")
        frames = table.column("frame").to_numpy()
        _check_frame_order(d / "images.parquet", frames, *self._shard_frames(i // self.shard_frames))
        rows = _frame_rows(table, frames, i)
        views = rows.column("view").to_numpy()
        if not np.array_equal(views, np.arange(self.num_views)):   # each image goes with its camera
            raise DatasetError(f"{d / 'images.parquet'}: frame {i}: views {views.tolist()} stored, expected one "
                               f"image for each of the rig's {self.num_views} cameras in order (0..{self.num_views - 1})")
        col = "depth_png" if depth else "rgb_png"
        out = []
        for v, blob in enumerate(rows.column(col).to_pylist()):
            try:
                img = np.asarray(Image.open(io.BytesIO(blob)))
            except (OSError, ValueError, TypeError) as e:
                raise DatasetError(f"{d / 'images.parquet'}: frame {i} view {v}: {col} is not a readable "
                                   f"PNG ({type(e).__name__})") from None
            out.append(img.astype(np.float32) / 1000.0 if depth else img)
        return out

    def frames(self, labels: bool = True):
        for i in range(self.num_frames):
            yield self.frame(i, labels=labels)

    def persons(self, labels: bool = True, enlarge: float = 0.2, boxes=None, min_points: int = 0):
        """Per-person samples (`sim.persons.PersonSample`, the one sample type the pose
        stages use): the points in the person's (enlarged) box, the cube centre and the person's
        2D detections in every view. Boxes default to the stored ground-truth boxes; pass
        `boxes={frame_index: (boxes (P,7), person_ids (P,))}` to use detections instead."""
        from sim.persons import PersonSample, person_crops

        if not labels:
            raise DatasetError(f"{self.root}: persons(labels=False): per-person 2D detections are grouped by "
                               "true person, a label; link frame.detections to boxes instead "
                               "(pipeline.adapt.association)")
        for f in self.frames(labels=True):
            if boxes is not None:
                fb, fids = boxes.get(f.index, (np.zeros((0, 7)), np.zeros(0, dtype=np.int64)))
            else:
                fb, fids = f.boxes, f.person_ids
            crops = person_crops(f.points, fb, enlarge=enlarge, track_ids=fids)
            for crop in crops:
                if len(crop.points) < min_points:
                    continue
                k = np.flatnonzero(f.person_ids == crop.track_id)
                det2d = f.det2d[k[0]] if len(k) else np.full((len(f.cameras), 15, 3), np.nan, np.float32)
                joints = f.joints15[k[0]] if (labels and f.joints15 is not None and len(k)) else None
                yield PersonSample(points=crop.points, center=crop.center, cameras=f.cameras, det2d=det2d,
                                   joints15=joints, person_id=int(crop.track_id), frame_index=f.index,
                                   meta={"box": crop.box})

