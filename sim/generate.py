"""Generate a dataset: scene frames -> sensors -> labels -> Parquet shards.

`FrameSimulator.simulate(i)` is a pure function of (config, seed, i); `generate_dataset` groups frames
into shards, skips shards that are already complete (resume), and can spread shards over local
worker processes.
"""
from __future__ import annotations

import atexit
import hashlib
import io
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim import shards
from sim.config import SimConfig, to_plain
from sim.dataset import LidarInfo, Rig
from sim.labels import (detection_lists, fit_boxes, heading_yaw, occlusion_mask, point_labels, project_joints,
                        simulate_detections)
from sim.rigs import build_cameras, build_lidars
from sim.rng import rng_for
from sim.skeleton import JOINTS15
from sim.typed_config import first_difference


def _png(array: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def data_config(cfg: SimConfig) -> dict:
    """The settings that change the data: all but workers, progress bars, the output path and the
    DVC splits. meta.json records these, so a dataset's files do not depend on where or with how
    many workers it was written."""
    plain = to_plain(cfg)
    plain.pop("out", None)
    plain.pop("splits", None)
    plain["output"] = {k: v for k, v in plain["output"].items() if k not in ("workers", "progress")}
    return plain


def config_fingerprint(cfg: SimConfig) -> str:
    """Hash of everything that changes the data (not workers, progress bars or the output path),
    including the joint definitions of the code (a dataset labelled with another neck is not
    resumed into)."""
    return fingerprint_of(data_config(cfg))


def fingerprint_of(config: dict) -> str:
    """The fingerprint of a dataset's recorded config (meta.json `config`, i.e. data_config)."""
    from sim.skeleton import JOINT_DEFINITION

    key = json.dumps(config, sort_keys=True) + JOINT_DEFINITION
    return hashlib.sha256(key.encode()).hexdigest()[:16]


@dataclass
class FrameRecord:
    index: int
    time: float
    points: np.ndarray
    point_lidar: np.ndarray
    point_intensity: np.ndarray
    point_time: np.ndarray
    point_person: np.ndarray
    point_part: np.ndarray
    person_ids: np.ndarray
    joints15: np.ndarray
    coco17: np.ndarray
    boxes: np.ndarray
    actions: list
    heights: np.ndarray
    colors: np.ndarray
    joints2d: np.ndarray
    in_image: np.ndarray
    visible: np.ndarray
    det2d: np.ndarray
    rgb: list | None = None
    depth: list | None = None
    detections: list | None = None   # per view (D_v, 15, 3): unordered, no person ids


class FrameSimulator:
    """Everything needed to simulate frames of one config; built once per worker process."""

    def __init__(self, cfg: SimConfig, threads: int | None = None):
        from sim.raycast_layers import LayeredRaycaster
        from sim.rigs import scene_config_from_rig
        from sim.scene import SceneSequence

        self.cfg = cfg
        self.cameras = build_cameras(cfg.rig)
        self.lidars = build_lidars(cfg.rig, cfg.lidar)
        self.scene = SceneSequence(scene_config_from_rig(cfg.rig, cfg.fps, cfg.frames), cfg.avatars, cfg.motion, cfg.seed)
        # workers x threads = cores: parallel shard workers must not oversubscribe the CPU
        caster_args = {"nthreads": threads} if (threads and cfg.raycaster == "open3d") else {}
        self.caster = LayeredRaycaster(cfg.raycaster, **caster_args)
        self.renderer = None
        if cfg.render.enabled:
            from sim.render import Renderer

            self.renderer = Renderer(cfg.render)
        self._static_uploaded = False
        self._proxy = None  # built from frame 0's first body (all avatars share one topology)

    def simulate(self, i: int) -> FrameRecord:
        cfg = self.cfg
        sf = self.scene.frame(i)
        P = len(sf.person_ids)
        if cfg.raycast_faces > 0:
            if self._proxy is None:
                from sim.proxy import RaycastProxy

                # Always from person 0 of frame 0, whichever frame this process simulates first: the
                # decimation depends on the pose it starts from, and a proxy built from another frame
                # gave resumed and multi-worker runs different points (issue 13).
                sf0 = sf if i == 0 else self.scene.frame(0)
                self._proxy = RaycastProxy(sf0.vertices[0], sf0.faces, sf0.vertex_part, cfg.raycast_faces)
            cast_vertices, cast_faces = self._proxy.vertices(sf.vertices), self._proxy.faces
            face_part = self._proxy.face_part
        else:
            cast_vertices, cast_faces = sf.vertices, sf.faces
            face_part = sf.vertex_part[sf.faces[:, 0]].astype(np.int16)
        # props never move within a sequence: their layer is built once
        self.caster.set_static([(m.vertices, m.faces) for m in sf.props], key="props")
        self.caster.build([(cast_vertices[p], cast_faces) for p in range(P)])

        # LiDAR: every sensor has its own noise stream, keyed by (seed, sensor, frame); one batched cast
        from sim.lidar import lidar_rng, scan_rig

        rngs = [lidar_rng(cfg.seed, s, i, lidar.seed_offset) for s, lidar in enumerate(self.lidars)]
        pts, lid, inten, ptime, person, part = [], [], [], [], [], []
        if cfg.lidar_sampling == "depth_image":  # the paper's way: rosette samples of a depth image
            from sim.lidar import scan_depth_image

            scans = [scan_depth_image(l, self.caster, r) for l, r in zip(self.lidars, rngs)]
        else:
            scans = scan_rig(self.lidars, self.caster, rngs)
        for s, scan in enumerate(scans):
            pp, pa = point_labels(scan.mesh_id, scan.prim_id, sf.person_ids, face_part, P)
            pts.append(scan.points)
            lid.append(np.full(len(scan.points), s, dtype=np.int16))
            inten.append(scan.intensity)
            ptime.append(scan.ray_time)
            person.append(pp)
            part.append(pa)
        if not scans:  # a rig without any LiDAR (camera-only nodes): an empty cloud, the same columns
            pts, lid, inten, ptime = [np.zeros((0, 3))], [np.zeros(0, np.int16)], [np.zeros(0)], [np.zeros(0)]
            person, part = [np.zeros(0, np.int32)], [np.zeros(0, np.int16)]

        joints2d, in_image, depth = project_joints(sf.joints15, self.cameras)
        occluded = occlusion_mask(self.caster, self.cameras, sf.joints15, np.arange(P),
                                  cfg.labels.occlusion_tolerance_m)
        visible = in_image & ~occluded
        det2d = simulate_detections(joints2d, in_image, visible, depth, self.cameras, cfg.labels,
                                    rng_for(cfg.seed, "det2d", i))
        boxes = fit_boxes(sf.vertices, heading_yaw(sf.joints15), cfg.labels.box_margin_m)
        rec = FrameRecord(
            index=i, time=float(sf.time), points=np.concatenate(pts).astype(np.float32),
            point_lidar=np.concatenate(lid), point_intensity=np.concatenate(inten).astype(np.float32),
            point_time=np.concatenate(ptime).astype(np.float32), point_person=np.concatenate(person),
            point_part=np.concatenate(part), person_ids=np.asarray(sf.person_ids, dtype=np.int64),
            joints15=sf.joints15, coco17=sf.coco17, boxes=boxes, actions=list(sf.actions),
            heights=sf.vertices[..., 2].max(axis=1) - sf.vertices[..., 2].min(axis=1),
            colors=np.asarray(sf.colors, dtype=np.float32), joints2d=joints2d, in_image=in_image,
            visible=visible, det2d=det2d,
            # a stream of its own, so the per-person columns stay what they were without it
            detections=detection_lists(det2d, self.cameras, cfg.labels, rng_for(cfg.seed, "det2d_lists", i)))
        if self.renderer is not None:
            from sim.render import RenderMesh

            if not self._static_uploaded:  # props do not move: upload them once
                self.renderer.set_static_meshes([RenderMesh(m.vertices, m.faces, color=tuple(m.color), name=m.name)
                                                 for m in sf.props])
                self._static_uploaded = True
            people = [RenderMesh(sf.vertices[p], sf.faces, vertex_colors=self.scene.vertex_colors[p],
                                 name=f"person{int(sf.person_ids[p])}") for p in range(P)]
            views = self.renderer.render_views(self.cameras, people)
            rec.rgb = [v[0] for v in views]
            rec.depth = [v[1] for v in views]
        return rec


def image_scale(cfg: SimConfig) -> float:
    """Stored image size / calibrated size (as sim.render.Renderer.output_camera sizes images)."""
    cameras = build_cameras(cfg.rig)  # one resolution when render.width/height is set (checked)
    if cfg.render.width is not None and cameras:
        return cfg.render.width / cameras[0].width
    if cfg.render.height is not None and cameras:
        return cfg.render.height / cameras[0].height
    return float(cfg.render.scale)


def shard_tables(records: list[FrameRecord], num_views: int) -> dict:
    """Concatenate frame records into the six tables of one shard (rows sorted by frame)."""
    cat = np.concatenate
    frames = shards.make_table("frames", {
        "frame": [r.index for r in records], "time": [r.time for r in records],
        "num_points": [len(r.points) for r in records], "num_people": [len(r.person_ids) for r in records]})
    pts = shards.make_table("points", {
        "frame": cat([np.full(len(r.points), r.index, np.int32) for r in records]),
        "lidar": cat([r.point_lidar for r in records]),
        "x": cat([r.points[:, 0] for r in records]), "y": cat([r.points[:, 1] for r in records]),
        "z": cat([r.points[:, 2] for r in records]),
        "intensity": cat([r.point_intensity for r in records]), "time": cat([r.point_time for r in records]),
        "person": cat([r.point_person for r in records]), "part": cat([r.point_part for r in records])})
    persons = shards.make_table("persons", {
        "frame": cat([np.full(len(r.person_ids), r.index, np.int32) for r in records]),
        "person": cat([r.person_ids for r in records]).astype(np.int32),
        "joints15": cat([r.joints15.reshape(-1, 45) for r in records]),
        "coco17": cat([r.coco17.reshape(-1, 51) for r in records]),
        **{f"box_{k}": cat([r.boxes[:, j] for r in records]) for j, k in enumerate(("cx", "cy", "cz", "l", "w", "h", "yaw"))},
        "num_points": cat([[int((r.point_person == pid).sum()) for pid in r.person_ids] for r in records]).astype(np.int32),
        "action": sum((r.actions for r in records), []),
        "height_m": cat([r.heights for r in records]),
        "color": cat([r.colors.reshape(-1, 3) for r in records])})
    views = shards.make_table("views", {
        "frame": cat([np.full(len(r.person_ids) * num_views, r.index, np.int32) for r in records]),
        "person": cat([np.repeat(r.person_ids, num_views) for r in records]).astype(np.int32),
        "view": cat([np.tile(np.arange(num_views), len(r.person_ids)) for r in records]).astype(np.int16),
        "joints2d": cat([r.joints2d.reshape(-1, 30) for r in records]),
        "in_image": cat([r.in_image.reshape(-1, 15) for r in records]),
        "visible": cat([r.visible.reshape(-1, 15) for r in records]),
        "det2d": cat([r.det2d.reshape(-1, 45) for r in records])})
    img_cols = {"frame": [], "view": [], "width": [], "height": [], "rgb_png": [], "depth_png": []}
    for r in records:
        for v in range(num_views if r.rgb is not None else 0):
            img_cols["frame"].append(r.index)
            img_cols["view"].append(v)
            img_cols["height"].append(r.rgb[v].shape[0])
            img_cols["width"].append(r.rgb[v].shape[1])
            img_cols["rgb_png"].append(_png(r.rgb[v]))
            # depth as 16-bit millimetres (0 = no surface), lossless in PNG
            d_mm = np.clip(np.nan_to_num(r.depth[v], nan=0.0) * 1000.0, 0, 65535).astype(np.uint16)
            img_cols["depth_png"].append(_png(d_mm))
    images = shards.make_table("images", img_cols)
    det_rows = [(r.index, v, k, d) for r in records for v, dets in enumerate(r.detections or [])
                for k, d in enumerate(dets)]
    detections = shards.make_table("detections", {
        "frame": np.array([row[0] for row in det_rows], np.int32),
        "view": np.array([row[1] for row in det_rows], np.int16),
        "index": np.array([row[2] for row in det_rows], np.int16),
        "det2d": np.array([row[3] for row in det_rows], np.float32).reshape(-1, 45)})
    return {"frames": frames, "points": pts, "persons": persons, "views": views, "detections": detections,
            "images": images}


_WORKER_SIM: dict[str, FrameSimulator] = {}


def _simulator(cfg: SimConfig, threads: int | None = None) -> FrameSimulator:
    key = config_fingerprint(cfg)
    if key not in _WORKER_SIM:
        _WORKER_SIM.clear()
        _WORKER_SIM[key] = FrameSimulator(cfg, threads)
    return _WORKER_SIM[key]


def _release_simulators() -> None:
    """Free the cached simulators' GL contexts while the interpreter is still whole. Left to garbage
    collection at exit, PyOpenGL can no longer import itself and logs "Platform import failed
    (likely during shutdown)" for each GL call of the clean-up: five lines after every `python -m sim`."""
    for simulator in _WORKER_SIM.values():
        if simulator.renderer is not None:
            simulator.renderer.close()
    _WORKER_SIM.clear()


atexit.register(_release_simulators)


def generate_shard(cfg: SimConfig, out: Path, shard: int, progress=None, threads: int | None = None,
                   before_commit=None) -> int:
    sim = _simulator(cfg, threads)
    lo = shard * cfg.output.shard_frames
    hi = min(cfg.frames, lo + cfg.output.shard_frames)
    records = []
    for i in range(lo, hi):
        records.append(sim.simulate(i))
        if progress is not None:
            progress.update(1)
    shards.write_shard(out, shard, shard_tables(records, len(sim.cameras)), before_commit=before_commit)
    return hi - lo


def config_difference(old, new) -> str | None:
    """The first setting where two recorded configs (data_config dicts) differ, with both values,
    e.g. "frames: 2 there, 3 here"; None when they agree."""
    found = first_difference(old, new)
    if found is None:
        return None
    key, there, here = found
    return f"{key}: {_short(there)} there, {_short(here)} here"


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def prepare_output(out: str | Path, fingerprint: str, seed: int, config: dict | None = None) -> bool:
    """Check that `out` may receive this dataset, before anything is written; returns whether it
    already holds (part of) it. `out` must be absent, an empty folder, or a dataset of this config
    (meta.json with the same fingerprint); anything else stops with one line naming the path, and
    nothing in it is touched. A folder holding only this writer's own temporary files (a run killed
    before it wrote meta.json) counts as empty."""
    from sim.config import ConfigError
    from sim.dataset import DatasetError

    if not str(out).strip():
        raise ConfigError("out: empty; name the folder to write the dataset to")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(f"{out}: exists and is not a folder; choose another out=")
    if not out.exists():
        return False
    meta_path = out / "meta.json"
    if not meta_path.exists():
        try:
            stray = sorted(e.name for e in os.scandir(out) if not shards.is_own_temp(e.name))
        except OSError as e:
            raise DatasetError(f"{out}: cannot list the folder ({e.strerror})") from None
        if stray:
            raise DatasetError(f"{out}: not empty and not a dataset (no meta.json; holds {stray[0]!r}"
                               f"{f' and {len(stray) - 1} more' if len(stray) > 1 else ''}); "
                               "choose an empty or new folder for out=")
        return False
    try:
        old = json.loads(meta_path.read_bytes())
    except (OSError, ValueError) as e:
        raise DatasetError(f"{meta_path}: unreadable or not JSON ({type(e).__name__}); "
                           "not a dataset this run can resume: choose another out=") from None
    if not isinstance(old, dict) or old.get("fingerprint") != fingerprint:
        theirs = old.get("seed") if isinstance(old, dict) else None
        if theirs != seed:
            why = f"another seed: {theirs} there, {seed} here"
        else:  # name the setting (meta.json records the config); a code change alters the joints
            diff = config_difference(old.get("config"), config) if config is not None else None
            why = f"another config: {diff}" if diff else "another version of the joint definitions or config"
        raise DatasetError(f"{out}: already holds a dataset of {why}; choose another out= or delete that folder")
    return True


def _damaged_shards(out: Path, done: set[int]) -> set[int]:
    """The complete shards of a dataset being resumed whose files no longer match their recorded
    sha256 (a disk error, a partial copy, an edit): each is named in a warning and simulated again
    (the same config and seed give the same bytes), instead of being kept and passed off as
    verified (sim.verify's check of one shard: its messages). Reads every shard file once."""
    import warnings

    from sim.verify import verify_shard

    try:
        recorded = json.loads((out / "meta.json").read_bytes()).get("checksums")
    except (OSError, ValueError, AttributeError):
        recorded = None
    damaged = set()
    for index in sorted(done):
        problems = verify_shard(out, index, recorded if isinstance(recorded, dict) else None)
        if problems:
            more = f" (and {len(problems) - 1} more problem(s) of the shard)" if len(problems) > 1 else ""
            warnings.warn(f"{problems[0]}{more}; the shard is simulated again", RuntimeWarning, stacklevel=3)
            damaged.add(index)
    return damaged


def _warn_incomplete_shards(out: Path, complete: set[int], n_shards: int) -> None:
    """A shard folder lacking a table or its manifest (shards are renamed into place whole, so:
    a file deleted or lost since) is simulated again like a missing one, and said so."""
    import warnings

    for index in range(n_shards):
        d = out / shards.shard_name(index)
        if index not in complete and d.is_dir():
            missing = [f for f in [*(f"{t}.parquet" for t in shards.TABLES), shards.CHECKSUMS] if not (d / f).is_file()]
            warnings.warn(f"{d}: incomplete (no {', '.join(missing)}); the shard is simulated again",
                          RuntimeWarning, stacklevel=3)


def _complete_shards(out: Path) -> set[int]:
    """Indices of the complete shards under `out`, from one listing (no stat per expected shard)."""
    done = set()
    with os.scandir(out) as it:
        for e in it:
            m = re.fullmatch(r"shard-(\d{5,})", e.name)
            if m and e.is_dir() and shards.shard_complete(out, int(m.group(1))):
                done.add(int(m.group(1)))
    return done


def generate_dataset(cfg: SimConfig, out: str | Path | None = None, workers: int | None = None) -> Path:
    """Write (or resume) the dataset of `cfg` under `out`. Returns the dataset path.

    Bad output folders and impossible settings stop with one line (a UserError) before anything
    is written."""
    from sim.dataset import DatasetError
    from sim.preflight import preflight

    out = cfg.out if out is None else out
    workers = workers or cfg.output.workers
    preflight(cfg, out, workers)
    config = data_config(cfg)
    fingerprint = fingerprint_of(config)
    resuming = prepare_output(out, fingerprint, cfg.seed, json.loads(json.dumps(config)))
    out = Path(out)
    meta_path = out / "meta.json"
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not os.access(out, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied")
        if resuming:  # a dataset of this config: only its own leftovers are removed
            shards.clean_partial(out)
        n_shards = -(-cfg.frames // cfg.output.shard_frames)
        done = _complete_shards(out) & set(range(n_shards))
        if resuming:
            _warn_incomplete_shards(out, done, n_shards)
            done -= _damaged_shards(out, done)
        todo = [s for s in range(n_shards) if s not in done]
        if not resuming or todo:
            cameras, lidars = build_cameras(cfg.rig), build_lidars(cfg.rig, cfg.lidar)
            rig = Rig(cameras=cameras, lidars=[LidarInfo(l.name, l.pose, to_plain(l.model_config)) for l in lidars],
                      image_scale=image_scale(cfg))
            meta = {"schema_version": shards.SCHEMA_VERSION, "fingerprint": fingerprint,
                    "num_frames": cfg.frames, "shard_frames": cfg.output.shard_frames, "fps": cfg.fps,
                    "seed": cfg.seed, "images": bool(cfg.render.enabled), "rig": rig.to_dict(),
                    "joints15": list(JOINTS15),
                    "config": config}
            # no timestamps: the same config and seed give byte-identical files (and DVC hashes)
            shards.write_meta(meta_path, meta)
    except OSError as e:
        raise DatasetError(f"{e.filename or out}: cannot write the dataset ({e.strerror or e})") from None
    if todo:
        _simulate_shards(cfg, out, todo, workers)
    # complete: meta.json lists every shard file's sha256 (from the manifests written with each shard)
    meta = json.loads(meta_path.read_text())
    if "checksums" not in meta or todo:
        shards.write_meta(meta_path, {**meta, "checksums": shards.shard_checksums(out, n_shards)})
    return out


def _parent_watchdog(parent: int) -> None:
    """In a worker: exit at once when the parent process is gone (killed with -9, say), instead of
    simulating and writing shards for nobody. A killed parent's children are re-parented, so
    os.getppid() changes."""
    import threading
    import time

    def watch():
        while os.getppid() == parent:
            time.sleep(0.05)
        os._exit(3)

    threading.Thread(target=watch, daemon=True, name="parent-watchdog").start()


def _check_parent(parent: int) -> None:
    if os.getppid() != parent:  # no shard appears after the parent died
        os._exit(3)


def _init_worker(parent: int, threads: int) -> None:
    import torch

    _parent_watchdog(parent)
    torch.set_num_threads(threads)


def _worker_job(job):
    cfg, out, shard, threads, parent = job
    import functools

    return generate_shard(cfg, Path(out), shard, threads=threads,
                          before_commit=functools.partial(_check_parent, parent))


def _simulate_shards(cfg: SimConfig, out: Path, todo: list[int], workers: int) -> None:
    from tqdm import tqdm

    frames_todo = sum(min(cfg.frames, (s + 1) * cfg.output.shard_frames) - s * cfg.output.shard_frames for s in todo)
    if workers == 1 or len(todo) == 1:
        with tqdm(total=frames_todo, desc=f"simulate {out.name}", unit="frame",
                  disable=not cfg.output.progress) as bar:
            for s in todo:
                generate_shard(cfg, out, s, progress=bar)
    else:
        from concurrent.futures import as_completed
        from concurrent.futures.process import BrokenProcessPool

        from sim.config import ConfigError

        workers = min(workers, len(todo))
        threads = max(1, (os.cpu_count() or 1) // workers)  # workers x threads = cores
        pool = _worker_pool(workers, threads)
        with tqdm(total=frames_todo, desc=f"simulate {out.name} ({workers} workers)", unit="frame",
                  disable=not cfg.output.progress) as bar:
            futures = [pool.submit(_worker_job, (cfg, str(out), s, threads, os.getpid())) for s in todo]
            try:
                for f in as_completed(futures):
                    bar.update(f.result())
            except BrokenProcessPool:
                _close_pool()
                raise ConfigError("output.workers: a worker process failed to start or died (out of "
                                  "memory?); the complete shards are kept, rerun to resume. A script "
                                  "that sets workers > 1 needs an `if __name__ == '__main__':` guard") from None
            finally:
                for f in futures:  # after an error: no queued shard starts
                    f.cancel()


_POOL: dict = {"key": None, "pool": None}


def _close_pool() -> None:
    if _POOL["pool"] is not None:
        _POOL["pool"].shutdown(wait=True, cancel_futures=True)
    _POOL.update(key=None, pool=None)


def _worker_pool(workers: int, threads: int):
    """Spawned worker processes (not joblib/loky: no /dev/shm memmapping folders), kept for later
    calls in this process as loky's executor was, so a second dataset finds its workers (and their
    simulators) warm. The workers watch this process (_parent_watchdog): a killed run leaves no
    process behind, and no shard is written after it died."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    key = (workers, threads, os.getpid())
    if _POOL["key"] != key or getattr(_POOL["pool"], "_broken", False):
        _close_pool()
        _POOL.update(key=key, pool=ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                                       initializer=_init_worker,
                                                       initargs=(os.getpid(), threads)))
    return _POOL["pool"]
