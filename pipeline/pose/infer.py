"""Inference: 3D poses with per-joint entropy for every person of a frame, and a CLI (a frame or a sequence).

    from pipeline.pose.infer import estimate_poses
    poses = estimate_poses(estimator, points, cameras, det2d, boxes=boxes)

Person cubes are centred (pipeline.crops) at the bounding-box centre of the person's points: taken
from `person_points` (per-person clouds, as LiCamPose ships them) or cropped from the scene cloud by
`boxes` (detector or ground-truth), or, with `crop_scene`, the scene's points in the box around
each person's cloud (the CLI's default for LiCamPose folders with a scene cloud: the networks were
trained on box crops; measured by pipeline.analysis.capture_placement, docs/pose.md). Fallbacks, in order, for a person without points: the box
centre; without a box either, the mid-point of the DLT-triangulated 2D detections (camera evidence
only). A person with neither points, box nor two views of any joint cannot be placed and is skipped
with its reason in `PersonPose.note`.

CLI (user data in the LiCamPose layouts, or a simulated dataset):
    python -m pipeline.pose.infer --checkpoint data/pose/fused.pt --licampose DIR [--frame 0]
        [--out poses.json] [--render overlay.jpg] [--pose2d auto|estimator|provided] [--bare-clouds]
    python -m pipeline.pose.infer --checkpoint data/pose/fused.pt --sim data/sim/test --frame 0
    python -m pipeline.pose.infer --checkpoint data/pose/fused.pt --licampose DIR --frames all --out poses/
A sequence (--frames all | 0-99 | 0,5,7): --out is a folder, one JSON a frame (<frame:06d>.json,
each the single-frame document plus the run's identity) and summary.json (counts, plausible
bones, person-weighted metrics when the data hold labels); --render a folder of overlays. Each
frame file is written atomically as it is done, so an interrupted run resumes: a rerun keeps the
frames written with the same identity (source, checkpoint contents, --pose2d, --tta-views,
--bare-clouds, --calibration) and refuses to mix in another's, naming the setting; a frame written
by other code (an upgraded or edited toolkit, another torch or numpy: code_identity) or from input
files changed since is estimated again.
2D poses (--pose2d, pipeline.pose2d.source): auto uses the data's own and runs the embedded 2D
estimator on the images for the persons that have none.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.baselines.dlt import triangulate_joints
from pipeline.pose.predict import predict
from pipeline.pose.samples import PersonSample
from sim.atomic import atomic_path, json_text, write_json_atomic, write_text_atomic
from sim.dataset import DatasetError
from sim.errors import UserError, cli_entry
from sim.geometry import Camera
from sim.labels import keypoints_seen
from sim.persons import build_person_samples
from sim.skeleton import BONES15, JOINTS15


@dataclass
class PersonPose:
    person_id: int
    joints: np.ndarray        # (15, 3) world metres (NaN if the person could not be placed)
    entropy: np.ndarray       # (15,) nats; ln(G^3) is "no information"
    center: np.ndarray        # (3,) cube centre used
    num_points: int
    note: str = ""

    def bones_in_range(self, lo: float = 0.05, hi: float = 0.7) -> int:
        """How many of the skeleton's bones have a plausible length (lo..hi m; the adaptation's
        bone prior range): a quick check of a pose without labels."""
        L = np.linalg.norm(self.joints[[a for a, _ in BONES15]] - self.joints[[b for _, b in BONES15]], axis=-1)
        return int(((L >= lo) & (L <= hi)).sum())

    def to_dict(self) -> dict:
        return {"person_id": self.person_id, "joints15": np.round(self.joints, 4).tolist(),
                "entropy": np.round(self.entropy, 4).tolist(), "center": np.round(self.center, 4).tolist(),
                "num_points": self.num_points, "note": self.note, "joint_names": list(JOINTS15),
                "bones_in_range": self.bones_in_range(), "bones": len(BONES15)}


def cloud_box(points: np.ndarray) -> np.ndarray:
    """An upright box (7,) around a person's cloud: its axis-aligned extent, yaw 0."""
    lo, hi = points.min(0), points.max(0)
    return np.concatenate([(lo + hi) / 2, hi - lo, [0.0]])


def person_samples(points, cameras: list[Camera], det2d, boxes=None, person_points=None,
                   person_ids=None, enlarge: float = 0.2, crop_scene: bool = False,
                   frame_index: int = -1) -> tuple[list[PersonSample | None], list[str]]:
    """One PersonSample per person (None where it cannot be placed) and a note per person, from the
    one builder (sim.persons.build_person_samples); a person with neither points nor a box is
    placed at the mid-point of its DLT-triangulated 2D detections.

    crop_scene (with person_points and a scene cloud `points`): each person's cube holds the
    scene's points in the box around its cloud (cloud_box) enlarged by `enlarge`, the floor under
    it included, as a detector's box crops them in training; a person with an empty cloud is
    placed as one without points. Measured: `python -m pipeline.analysis.capture_placement`
    (docs/pose.md, "Inference on your own captures")."""
    det2d = np.asarray(det2d, dtype=np.float64)
    P = det2d.shape[0] if det2d.ndim == 4 else 0
    ids = list(range(P)) if person_ids is None else [int(i) for i in person_ids]

    def place(p):
        tri = triangulate_joints(cameras, det2d[p])
        ok = np.isfinite(tri).all(1)
        return (tri[ok].min(0) + tri[ok].max(0)) / 2 if ok.any() else None

    if not (crop_scene and person_points is not None and points is not None and len(points)):
        return build_person_samples(list(cameras), det2d, points=points, boxes=boxes,
                                    person_points=person_points, person_ids=ids,
                                    enlarge=enlarge, place=place, frame_index=frame_index)
    if len(person_points) != P:
        raise ValueError(f"person_points: {len(person_points)} clouds for {P} persons")
    clouds = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in person_points]
    clouds = [c[np.isfinite(c).all(1)] for c in clouds]
    boxed = [k for k in range(P) if len(clouds[k])]
    empty = [k for k in range(P) if not len(clouds[k])]
    groups = ((boxed, {"points": points, "boxes": [cloud_box(clouds[k]) for k in boxed]}),
              (empty, {"person_points": [clouds[k] for k in empty]}))
    samples, notes = [None] * P, [""] * P
    for group, where in groups:
        if group:
            s, n = build_person_samples(list(cameras), det2d[group], person_ids=[ids[k] for k in group],
                                        enlarge=enlarge, place=lambda j, g=group: place(g[j]),
                                        frame_index=frame_index, **where)
            for j, k in enumerate(group):
                samples[k], notes[k] = s[j], n[j]
    return samples, notes


def missing_input(estimator, sample: PersonSample) -> str:
    """Why `estimator` has nothing to go on for `sample` ("" when it has): no LiDAR points for a
    LiDAR-only network, no 2D pose in any view for a camera-only one, neither for the fused one.
    Such a person is listed as not placed with this reason rather than given the network's output
    on an empty input (a pose at the cube centre that no evidence supports)."""
    lidar = estimator.uses_lidar and len(sample.points) > 0
    camera = estimator.uses_camera and bool(keypoints_seen(sample.det2d).any())
    if lidar or camera:
        return ""
    modality = estimator.model_cfg.modality
    if modality == "lidar_only":
        return "cannot estimate: no LiDAR points (the lidar_only network's only input)"
    if modality == "camera_only":
        return "cannot estimate: no 2D pose in any view (the camera_only network's only input)"
    return "cannot estimate: no LiDAR points and no 2D pose in any view"


def estimate_poses(estimator, points, cameras: list[Camera], det2d, boxes=None, person_points=None,
                   person_ids=None, enlarge: float = 0.2, batch_size: int = 16,
                   tta_views: int = 1, crop_scene: bool = False) -> list[PersonPose]:
    """3D poses for every person of one frame (see module docstring for the inputs' roles).

    points (N, 3) scene cloud or None; det2d (P, V, 15, 3) full-resolution [u, v, score] with NaN
    or score 0 for missing joints/views; boxes (P, 7) or None; person_points: P clouds or None;
    tta_views: test-time views averaged per person (pipeline.pose.predict; 1 = one pass);
    crop_scene: see person_samples."""
    samples, notes = person_samples(points, cameras, det2d, boxes, person_points, person_ids, enlarge,
                                    crop_scene=crop_scene)
    for i, s in enumerate(samples):
        if s is not None and (why := missing_input(estimator, s)):
            samples[i], notes[i] = None, why
        elif s is not None and estimator.uses_camera and not keypoints_seen(s.det2d).any():
            # the counterpart of "no LiDAR points: camera evidence only", so a user sees both
            notes[i] = "; ".join(n for n in (notes[i], "no 2D pose in any view: LiDAR evidence only") if n)
    G = estimator.cube_cfg.grid
    out: list[PersonPose] = []
    todo = [i for i, s in enumerate(samples) if s is not None]
    joints, entropy = predict(estimator, [samples[i] for i in todo], batch_size, tta_views)
    results = {i: (joints[k], entropy[k].astype(np.float64)) for k, i in enumerate(todo)}
    ids = list(range(len(samples))) if person_ids is None else [int(i) for i in person_ids]
    for i, s in enumerate(samples):
        if s is None:
            out.append(PersonPose(ids[i], np.full((15, 3), np.nan), np.full(15, 3 * np.log(G)),
                                  np.full(3, np.nan), 0, notes[i]))
        else:
            j, h = results[i]
            out.append(PersonPose(s.person_id, j, h, s.center, len(s.points), notes[i]))
    return out


def render_overlay(image_paths, cameras: list[Camera], poses: list[PersonPose], out_path,
                   det2d=None, width: int = 1024):
    """Draw each pose's skeleton projected into every image (and the 2D detections as dots) and
    save the views tiled 2 x 2 (or in a row) as one picture."""
    from PIL import Image, ImageDraw

    colors = [(255, 60, 60), (60, 200, 60), (60, 120, 255), (255, 200, 0), (255, 0, 255), (0, 220, 220)]
    tiles, boxes = [], []
    for v, (source, cam) in enumerate(zip(image_paths, cameras)):
        if source is None:
            img = Image.new("RGB", (cam.width, cam.height), (40, 40, 40))
        elif isinstance(source, np.ndarray):           # decoded pixels (simulated datasets)
            img = Image.fromarray(source).convert("RGB")
        else:
            img = Image.open(source).convert("RGB")
        # the image may be stored at a fraction of the calibrated resolution (a simulated dataset's
        # image_scale): camera pixels map to image pixels as in Camera.scaled (pixel centres at
        # integers), for the skeletons, the detections and the crop box alike
        sx, sy = img.width / cam.width, img.height / cam.height

        def to_image(u, w, sx=sx, sy=sy):
            return (u + 0.5) * sx - 0.5, (w + 0.5) * sy - 0.5

        draw = ImageDraw.Draw(img)
        lw = max(2, img.width // 400)
        for p, pose in enumerate(poses):
            col = colors[p % len(colors)]
            uv, _ = cam.project(pose.joints)
            for a, b in BONES15:
                if np.isfinite(uv[[a, b]]).all():
                    draw.line([to_image(*uv[a]), to_image(*uv[b])], fill=col, width=lw)
            if det2d is not None:
                for u, vv, s in np.asarray(det2d)[p, v]:
                    if s > 0 and np.isfinite(u):
                        r = lw + 1
                        cu, cv = to_image(u, vv)
                        draw.ellipse([cu - r, cv - r, cu + r, cv + r], outline=(255, 255, 255))
        tiles.append(img)
        # crop the view to the union of the projected persons (people are small in court views)
        uvs = np.concatenate([cam.project(p.joints)[0] for p in poses]) if poses else np.zeros((0, 2))
        uvs = uvs[np.isfinite(uvs).all(1)]
        if len(uvs):
            lo, hi = np.array(to_image(*uvs.min(0))), np.array(to_image(*uvs.max(0)))
            pad = max(60.0 * sx, 0.6 * float((hi - lo).max()))
            box = (max(0, lo[0] - pad), max(0, lo[1] - pad), min(img.width, hi[0] + pad), min(img.height, hi[1] + pad))
            boxes.append(box if box[2] - box[0] >= 1 and box[3] - box[1] >= 1 else (0, 0, img.width, img.height))
        else:
            boxes.append((0, 0, img.width, img.height))
    tiles = [t.crop(tuple(int(c) for c in bx)) for t, bx in zip(tiles, boxes)]
    tw = width // 2
    tiles = [t.resize((tw, max(1, int(t.height * tw / t.width)))) for t in tiles]
    th = max(t.height for t in tiles)
    cols = 2
    rows = -(-len(tiles) // cols)
    canvas = Image.new("RGB", (cols * tw, rows * th), (0, 0, 0))
    for i, t in enumerate(tiles):
        canvas.paste(t, ((i % cols) * tw, (i // cols) * th))
    with atomic_path(out_path) as tmp:
        canvas.save(tmp, format=Image.registered_extensions().get(Path(out_path).suffix.lower(), "PNG"))
    return Path(out_path)


def pose2d_mode(estimator, cameras, args) -> str:
    """The --pose2d mode this frame is run with: the provided 2D poses (no estimator run) when the
    network reads no camera input or the rig has no camera, since there is nothing to estimate
    for or on. A camera_only network on a rig without cameras is an error; a fused one goes on
    with LiDAR evidence only, and says so."""
    source = args.licampose or args.sim
    if estimator.uses_camera and not len(cameras):
        if not estimator.uses_lidar:
            raise UserError(f"{args.checkpoint}: a camera_only network, and {source} has no camera")
        print(f"note: {source} has no camera: the fused network gets LiDAR evidence only", file=sys.stderr)
    return args.pose2d if estimator.uses_camera and len(cameras) else "provided"


@dataclass
class FrameResult:
    """One frame's estimates and what the document, the scoring and the overlay need of it."""
    poses: list[PersonPose]
    det2d: np.ndarray
    cameras: list[Camera]
    images: list
    labels: np.ndarray | None
    missing_images: list[str]
    pose2d: str                # the --pose2d mode the frame was run with (pose2d_mode)


def _licampose_frame(est, folder, frame: int, args, pose2d: str | None) -> FrameResult:
    from pipeline.pose2d.source import det2d_for_licampose

    fr = folder.load(frame)
    mode = pose2d or pose2d_mode(est, fr.cameras, args)
    if len(fr.person_ids):
        det, notes2d = det2d_for_licampose(args.licampose, fr, mode)
        poses = estimate_poses(est, fr.points, fr.cameras, det, person_points=fr.person_points,
                               person_ids=fr.person_ids, tta_views=args.tta_views,
                               crop_scene=bool(fr.meta.get("scene_cloud")) and not args.bare_clouds)
    else:   # an empty frame of a sequence (the single-frame CLI refuses it before)
        det, notes2d, poses = np.zeros((0, len(fr.cameras), 15, 3)), [], []
    _add_notes(poses, notes2d)
    missing = [c.name or str(v) for v, (c, im) in enumerate(zip(fr.cameras, fr.image_paths)) if im is None]
    return FrameResult(poses, det, fr.cameras, fr.image_paths, fr.joints15, missing, mode)


def _sim_frame(est, ds, frame: int, args, pose2d: str | None, render: bool) -> FrameResult:
    from pipeline.pose2d.source import det2d_for_sim

    fr = ds.frame(frame, labels=True)
    mode = pose2d or pose2d_mode(est, fr.cameras, args)
    det, notes2d = det2d_for_sim(fr, mode)
    poses = estimate_poses(est, fr.points, fr.cameras, det, boxes=fr.boxes, person_ids=fr.person_ids,
                           tta_views=args.tta_views)
    _add_notes(poses, notes2d)
    images, missing = [None] * len(fr.cameras), []
    if render:   # decoded in memory; a corrupt images.parquet is an error naming it
        if ds.meta.get("images", False):
            images = fr.images()
        else:
            missing = [c.name or str(v) for v, c in enumerate(fr.cameras)]
    return FrameResult(poses, det, fr.cameras, images, fr.joints15, missing, mode)


def _add_notes(poses, notes2d):
    for pose, note in zip(poses, notes2d):   # a person without estimated 2D keeps its LiDAR evidence
        pose.note = "; ".join(n for n in (pose.note, note) if n)


def frame_document(frame: int, args, res: FrameResult) -> dict:
    """The JSON document of one frame: every person (placed or with the reason it is not), the
    plausible-bone count, and the metrics when the data hold 3D labels."""
    poses, labels = res.poses, res.labels
    doc = {"frame": frame, "checkpoint": str(args.checkpoint), "pose2d": args.pose2d,
           "persons": [p.to_dict() for p in poses]}
    not_placed = [p.person_id for p in poses if not np.isfinite(p.joints).all()]
    if not_placed:
        doc["persons_not_placed"] = not_placed
    if labels is not None and poses:  # 3D labels exist (simulated data, BasketBallSync joints/): score them
        from pipeline.metrics import pose_report

        joints = np.stack([p.joints for p in poses])
        has_label = np.isfinite(labels).all(axis=(1, 2))
        if not has_label.all():      # left out of the metrics, and said so (_unscored_note)
            doc["persons_without_labels"] = [p.person_id for p, ok in zip(poses, has_label) if not ok]
        labelled = has_label & np.isfinite(joints).all(axis=(1, 2))
        if labelled.any():
            rep = pose_report(joints[labelled], labels[labelled])
            doc["metrics"] = {k: rep[k] for k in ("mpjpe", "pa_mpjpe", "rr_mpjpe", "count")}
    placed = [p for p in poses if np.isfinite(p.joints).all()]
    doc["bones_in_range"] = f"{sum(p.bones_in_range() for p in placed)} of {len(BONES15) * len(placed)}"
    return doc


def _unscored_note(count: int) -> str:
    return (f"{count} {'person has' if count == 1 else 'persons have'} no complete 3D label (a non-finite joint in the data's labels): "
            "left out of the metrics (persons_without_labels)")


def _not_placed_note(res: FrameResult) -> str | None:
    bad = [p for p in res.poses if not np.isfinite(p.joints).all()]
    if not bad:
        return None
    reasons = sorted({p.note.split(";")[0] for p in bad})
    return (f"{len(bad)} of {len(res.poses)} persons could not be estimated ({'; '.join(reasons)}): "
            f"ids {[p.person_id for p in bad]}")


def run_identity(args) -> dict:
    """What a sequence's per-frame files were computed with (the source by its resolved path, the
    checkpoint by content): a rerun into the same --out keeps the frames done with the same
    identity and refuses a folder holding another's. The frames' input files are checked one by
    one (frame_inputs), so a frame whose files changed is estimated again."""
    from sim.shards import file_sha256

    return {"source": str(Path(args.licampose or args.sim).resolve()), "checkpoint_sha256": file_sha256(args.checkpoint),
            "pose2d": args.pose2d, "tta_views": args.tta_views, "bare_clouds": bool(args.bare_clouds),
            "calibration": str(Path(args.calibration).resolve()) if args.calibration else None}


def code_identity() -> dict:
    """What code estimates a frame: the toolkit's version, a digest of its sources (every .py file
    of the sim and pipeline packages, by path and content: an upgrade or a local edit changes it)
    and the versions of torch and numpy. A frame written by other code is estimated again (a
    resumed run must not keep frames of the old code beside frames of the new)."""
    import hashlib
    import importlib.metadata

    import torch

    import pipeline
    import sim

    h = hashlib.sha256()
    for package in (sim, pipeline):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*.py")):
            h.update(f"{package.__name__}/{path.relative_to(root).as_posix()}\0".encode())
            h.update(path.read_bytes())
    try:
        version = importlib.metadata.version("licam")
    except importlib.metadata.PackageNotFoundError:    # run from a source tree that is not installed
        version = None
    return {"toolkit": version, "sources_sha256": h.hexdigest(), "torch": torch.__version__, "numpy": np.__version__}


def files_digest(paths) -> str:
    """A digest of files by name, size and modification time (not content: a frame's images and
    clouds are read in full only when the frame is estimated)."""
    import hashlib

    h = hashlib.sha256()
    for p in paths:
        try:
            st = os.stat(p)
        except OSError as e:    # listed when the run began, gone since (a folder changed under a run)
            raise DatasetError(f"{p}: {e.strerror or 'cannot be read'} (it was in the folder when the run began)") from None
        h.update(f"{p}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def sim_frame_inputs(ds, frame: int) -> str:
    """A simulated frame's inputs: the dataset's fingerprint and its shard's recorded checksums."""
    import hashlib

    from sim.shards import shard_name

    shard = shard_name(frame // ds.shard_frames)
    sums = {k: v for k, v in (ds.meta.get("checksums") or {}).items() if k.startswith(shard + "/")}
    return hashlib.sha256(json_text({"fingerprint": ds.meta.get("fingerprint"), "checksums": sums}).encode()).hexdigest()


FRAME_FILE = re.compile(r"\d{6}\.json")


def existing_documents(out: Path, run: dict) -> dict[int, dict]:
    """{frame: document} of the frame files already in --out, all checked before any work: a file
    of that name that is not a frame document of this command, or one written by another run, is
    a UserError (it would be overwritten, or the folder would mix runs); so is a summary.json
    that is not one."""
    import json

    from sim.typed_config import first_difference

    docs = {}
    if not out.is_dir():
        return docs
    names = sorted(e.name for e in os.scandir(out) if FRAME_FILE.fullmatch(e.name) or e.name == "summary.json")
    for name in names:
        path = out / name
        try:
            doc = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise UserError(f"{path}: not a document of pipeline.pose.infer ({' '.join(str(e).split())[:80]}); "
                            "it would be overwritten: give another --out or remove it") from None
        if not isinstance(doc, dict) or "run" not in doc or (name != "summary.json" and not isinstance(doc.get("persons"), list)):
            raise UserError(f"{path}: not a document of pipeline.pose.infer; it would be overwritten: give another "
                            "--out or remove it")
        diff = first_difference(doc["run"], run)
        if diff:
            key, old, new = diff
            raise UserError(f"{path}: written by another run ({key} = {old!r}, this run {new!r}); give another "
                            "--out or remove that folder's frame files")
        if name != "summary.json":
            docs[int(name[:6])] = doc
    return docs


def _frame_list(frames: list[int]) -> str:
    """Frames as --frames takes them, runs of consecutive frames as first-last: 0-3,7."""
    runs = []
    for f in frames:
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    return ",".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)


def _sequence_summary(docs: list[dict], run: dict, code: dict) -> dict:
    """Totals over the frame documents of the folder (computed from them as written, so a resumed
    run gives the same summary as an uninterrupted one). Metrics: person-weighted means of the
    frames'."""
    frames = [d["frame"] for d in docs]
    persons = sum(len(d["persons"]) for d in docs)
    summary = {"frames": len(frames), "first_frame": frames[0], "last_frame": frames[-1], "run": run, "code": code,
               "persons": persons, "frames_without_persons": sum(not d["persons"] for d in docs),
               "persons_not_placed": sum(len(d.get("persons_not_placed", [])) for d in docs),
               "persons_without_labels": sum(len(d.get("persons_without_labels", [])) for d in docs)}
    scored = [d["metrics"] for d in docs if "metrics" in d]
    if scored:
        n = sum(m["count"] for m in scored)
        # a figure a frame leaves undefined (null: e.g. PA-MPJPE of a collapsed pose) stays undefined
        summary["metrics"] = {k: None if any(m[k] is None for m in scored) else sum(m[k] * m["count"] for m in scored) / n
                              for k in ("mpjpe", "pa_mpjpe", "rr_mpjpe")}
        summary["metrics"]["count"] = n
    good = [d["bones_in_range"].split(" of ") for d in docs]
    summary["bones_in_range"] = f"{sum(int(a) for a, _ in good)} of {sum(int(b) for _, b in good)}"
    return summary


def infer_sequence(est, frames: list[int], args, load_frame, frame_inputs) -> dict:
    """Every frame of `frames` into args.out/<frame>.json (atomic, one file a frame, resumable:
    a frame already written by the same run from the same input files is kept; one whose files
    changed is estimated again) and args.out/summary.json over every frame file of the folder;
    overlays into args.render/<frame>.jpg when asked. Returns the summary."""
    import json

    from tqdm import tqdm

    out = Path(args.out)
    run, code = run_identity(args), code_identity()
    done = existing_documents(out, run)      # before any work
    pose2d, kept, redone, recoded, notes = None, 0, 0, 0, set()
    for frame in tqdm(frames, desc="infer", unit="frame", disable=not sys.stderr.isatty()):
        inputs = frame_inputs(frame)
        old = done.get(frame)
        render_path = Path(args.render) / f"{frame:06d}.jpg" if args.render else None
        if old is not None and old.get("inputs") == inputs and old.get("code") == code and \
                (render_path is None or render_path.is_file()):
            kept += 1
            continue
        if old is not None:
            redone += old.get("inputs") != inputs
            recoded += old.get("inputs") == inputs and old.get("code") != code
        res = load_frame(frame, pose2d)
        pose2d = res.pose2d        # decided once (pose2d_mode): every frame of a sequence has its rig
        doc = {**frame_document(frame, args, res), "run": run, "inputs": inputs, "code": code}
        text = json_text(doc, indent=1)
        write_text_atomic(out / f"{frame:06d}.json", text)
        if not res.poses:
            notes.add("frames without persons (persons come from the folder's per-person clouds and 2D pose files)")
        if render_path is not None:
            if res.missing_images:
                notes.add("overlays of views without an image drawn on grey")
            render_overlay(res.images, res.cameras, res.poses, render_path, det2d=res.det2d)
        done[frame] = json.loads(text)     # as a resumed run reads it back
    # frames of the folder outside this selection that other code wrote stay, but out of the summary
    stale = sorted(f for f, d in done.items() if d.get("code") != code)
    summary = _sequence_summary([done[f] for f in sorted(done) if f not in stale], run, code)
    write_json_atomic(out / "summary.json", summary, indent=1)
    if kept:
        print(f"note: {kept} of {len(frames)} frames were already in {out} (same run, same input files) and kept",
              file=sys.stderr)
    if redone:
        print(f"note: {redone} frames estimated again: their input files changed since they were written",
              file=sys.stderr)
    if recoded:
        print(f"note: {recoded} frames estimated again: they were written by other code (the toolkit's "
              "sources, torch or numpy differ)", file=sys.stderr)
    if stale:
        print(f"note: {len(stale)} frames of {out} ({_frame_list(stale)}) were written by other code and are left "
              f"out of summary.json; estimate them again with --frames {_frame_list(stale)}", file=sys.stderr)
    for note in sorted(notes):
        print(f"note: {note}", file=sys.stderr)
    if summary["persons_without_labels"]:
        print(f"note: {_unscored_note(summary['persons_without_labels'])}", file=sys.stderr)
    if summary["frames"] > len(frames):
        print(f"note: {out} holds {summary['frames']} frames of this run; summary.json covers them all",
              file=sys.stderr)
    return summary


@cli_entry
def main(argv=None):
    from pipeline.cli import check_output_folder, check_output_path, check_outside, select_frames
    from pipeline.pose.train import load_estimator

    ap = argparse.ArgumentParser(prog="python -m pipeline.pose.infer",
                                 description="Estimate 3D poses (with per-joint entropy) for one frame or a sequence.")
    ap.add_argument("--checkpoint", required=True, help="a .pt written by the pretrain stage")
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--licampose", help="folder in the LiCamPose BasketBall / BasketBallSync layout")
    src.add_argument("--sim", help="dataset folder written by `python -m sim` (ground-truth boxes used)")
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--frame", type=int, default=0)
    which.add_argument("--frames", default=None,
                       help="a sequence: 'all', or e.g. 0-99 or 0,5,7; --out is then a folder (one JSON a "
                            "frame + summary.json, resumable) and --render a folder of overlays")
    ap.add_argument("--calibration", default=None, help="calibration.json (BasketBall; default: found)")
    ap.add_argument("--out", default=None, help="write poses as JSON here (default: stdout; with --frames: "
                                                "a folder, required)")
    ap.add_argument("--render", default=None, help="write an overlay picture of the poses here")
    ap.add_argument("--tta-views", type=int, default=1,
                    help="test-time views averaged per person (rotations about z + sub-voxel shifts; "
                         "more accurate, n times slower; the long run's metrics use 8)")
    ap.add_argument("--bare-clouds", action="store_true",
                    help="LiCamPose: cubes hold each person's own cloud only (default: with a scene cloud, "
                         "its points in the box around each person's cloud, as a detector's box crops them)")
    ap.add_argument("--pose2d", choices=["auto", "estimator", "provided"], default="auto",
                    help="2D poses: the data's own (provided), the embedded estimator on the images "
                         "(pipeline.pose2d), or auto: provided when the frame has any, else the estimator")
    args = ap.parse_args(argv)
    # every input and output is checked before the network runs
    if args.tta_views < 1:
        raise UserError(f"--tta-views: must be >= 1, got {args.tta_views}")
    sequence = args.frames is not None
    if sequence:
        if not args.out:
            raise UserError("--frames: give --out, the folder the frames' poses are written to")
        check_output_folder(args.out, "--out")
        if args.render:
            check_output_folder(args.render, "--render")
    else:
        for option, path in (("--out", args.out), ("--render", args.render)):
            if path:
                check_output_path(path, option)
    for option, path in (("--out", args.out), ("--render", args.render)):
        if path:   # the input's own files would be mixed with the outputs (and read back as input)
            check_outside(path, args.licampose or args.sim, option)
    est = load_estimator(args.checkpoint)
    if args.licampose:
        from pipeline.io.licampose import LiCamPoseFolder

        folder = LiCamPoseFolder(args.licampose, args.calibration)
        have = folder.frames
        load = lambda f, mode: _licampose_frame(est, folder, f, args, mode)   # noqa: E731
        inputs = lambda f: files_digest(folder.frame_files(f))                  # noqa: E731
    else:
        from sim.dataset import SimDataset

        ds = SimDataset(args.sim)
        have = list(range(len(ds)))
        load = lambda f, mode: _sim_frame(est, ds, f, args, mode, render=bool(args.render))   # noqa: E731
        inputs = lambda f: sim_frame_inputs(ds, f)                                          # noqa: E731
    source = args.licampose or args.sim
    if sequence:
        summary = infer_sequence(est, select_frames(args.frames, have, source), args, load, inputs)
        print(f"{summary['frames']} frames, {summary['persons']} persons ({summary['persons_not_placed']} not "
              f"placed, {summary['frames_without_persons']} frames without persons); plausible bones (0.05-0.7 m): "
              f"{summary['bones_in_range']}; written to {args.out}", file=sys.stderr)
        if "metrics" in summary:
            m = summary["metrics"]
            figures = ", ".join(f"{k} {'undefined' if m[k] is None else f'{m[k]:.1f} mm'}" for k in ("mpjpe", "pa_mpjpe"))
            print(f"{figures} over {m['count']} labelled persons", file=sys.stderr)
        return
    if args.sim and not 0 <= args.frame < len(have):   # a LiCamPose folder's load checks its own frames
        raise DatasetError(f"--frame {args.frame}: {source} holds " +
                           (f"frames 0 to {len(have) - 1}" if have else "no frames"))
    res = load(args.frame, None)
    if not res.poses and args.licampose:
        raise DatasetError(f"{args.licampose}: frame {args.frame} holds no persons "
                           "(no per-person cloud and no 2D pose file for it)")
    doc = frame_document(args.frame, args, res)
    for note in (_not_placed_note(res),
                 doc.get("persons_without_labels") and _unscored_note(len(doc["persons_without_labels"]))):
        if note:
            print(f"note: {note}", file=sys.stderr)
    print(f"plausible bones (0.05-0.7 m): {doc['bones_in_range']} over "
          f"{sum(np.isfinite(p.joints).all() for p in res.poses)} persons", file=sys.stderr)
    if args.out:
        write_json_atomic(args.out, doc, indent=1)
    else:
        sys.stdout.write(json_text(doc, indent=1))
    if args.render:
        if res.missing_images:
            print(f"note: no image for view(s) {', '.join(res.missing_images)}: drawn on grey", file=sys.stderr)
        render_overlay(res.images, res.cameras, res.poses, args.render, det2d=res.det2d)
        print(f"overlay written to {args.render}")


if __name__ == "__main__":
    main()
