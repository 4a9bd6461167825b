"""Adapt a pretrained pose network to your own unlabelled captures (LiCamPose folder layout).

    python -m pipeline.captures --checkpoint data/pose/fused.pt \\
        --licampose /data/court/seq1 /data/court/seq2 --out data/adapt_court/fused.pt
    python -m pipeline.pose.infer --checkpoint data/adapt_court/fused.pt --licampose /data/court/seq1 --frames all --out poses/

The study's `adapt` stage adapts to a simulated target rig; this command runs the same adaptation
(pipeline.adapt.loop: L = w1 L2D + w2 1(H_max < lambda) L3D + w3 Lprior, the settings of
`pose.adapt` in --params) on folders in the layouts of the public LiCamPose datasets
(pipeline.io.licampose: BasketBall, a real capture, or BasketBallSync; `../shared`'s FORMAT.md).
Each folder is one sequence: its frames in time order (all of them, or --frames).

Persons (--persons):
- clouds (default when a folder has per-person clouds, points_ped/, in any frame used): each person's cloud places
  its cube (with a scene cloud, points_pcd_roi/, the cube holds the scene's points in the
  enlarged box around the person's cloud, floor included, as a detector's box crops them), and
  its 2D poses are the files of its person id in every view. That grouping is the capture's own
  preprocessing (the authors' tracking), not a 3D label. A camera_only network needs no LiDAR:
  a person without a cloud (every person, on a rig without LiDAR) is placed at the mid-point of
  its DLT-triangulated 2D poses, as pipeline.pose.infer places it (counted as `placed_by_2d`;
  `unplaced` when no joint is seen in two views); the default on a folder without any cloud.
- detect: the person detector on the scene cloud (PointPillars with --detector, else the
  clustering baseline; over the clouds' x/y extent, behind the static-background model, one per
  sequence). Every view's 2D poses are pooled into one unordered list per view, without their
  person ids, and linked to the boxes by pipeline.adapt.association. This is the path of the
  study's simulated target (pipeline.adapt.data.frame_samples), and it needs no grouping at all.

2D poses (--pose2d): provided (the folder's files); auto (default: provided, and BlazePose on
the images for persons without 2D poses, in frames that have images); estimate (BlazePose for
everyone; pipeline.pose2d).

Labels are never read: 3D joints in a folder (BasketBallSync joints/) are dropped before any
sample is built (tested: a copy with joints/ added adapts to the same weights). Persons that
cannot serve are counted in the log, never dropped silently: `few_points` (a cloud or box with
fewer than pose.adapt.min_points points), `no_detections` (2D poses in fewer than
max(min_views, 1) views; a view counts with at least association.min_keypoints keypoints) and,
in detect mode, `frames_without_points` (no cloud to detect anyone in).

Output: the adapted checkpoint --out (a pose checkpoint that pipeline.pose.infer reads; written
after every epoch, and a rerun resumes from it), and beside it <out stem>_log.json: the folders,
frames, counts and the history of every epoch (loss parts, pseudo-labels kept by the entropy gate,
mean max entropy). Seeded: the same folders, checkpoint and settings give the same weights.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry
from sim.labels import keypoints_seen

PERSONS = ("clouds", "detect")


def _seen(det2d: np.ndarray, min_keypoints: int) -> np.ndarray:
    """(P, V): whether a person has at least `min_keypoints` detected keypoints in a view."""
    return keypoints_seen(det2d).sum(-1) >= min_keypoints


def frame_det2d(root, fr, pose2d: str) -> np.ndarray:
    """The frame's 2D poses (P, V, 15, 3) by `pose2d` (provided | auto | estimator, also spelt
    estimate; pipeline.pose2d.source: in `auto`, a frame without any image keeps its provided
    poses, nothing to estimate from)."""
    from pipeline.pose2d.source import det2d_for_licampose

    det, _ = det2d_for_licampose(root, fr, POSE2D_ALIASES.get(pose2d, pose2d))
    return np.asarray(det, np.float64)


# `estimate` was this CLI's word (the 2D module and pipeline.pose.infer say `estimator`): both work
POSE2D_ALIASES = {"estimate": "estimator"}


def cloud_samples(fr, det2d, data_cfg, counts: dict, place_by_2d: bool = False) -> list:
    """Label-free samples of one frame from its per-person clouds and their 2D poses. With a
    scene cloud, each person's cube holds the scene's points in the box around its cloud,
    enlarged by crop_enlarge (the floor under it included), as a detector box crops them: the
    networks were trained on such crops, and the bare person clouds lack the floor (measured:
    adapting on bare clouds ends several mm worse on box-cropped test persons, docs/adapt.md).
    place_by_2d (a camera_only network): a person with fewer than min_points points is placed by
    its triangulated 2D poses (pipeline.pose.infer.person_samples) instead of counted few_points."""
    from pipeline.pose.infer import person_samples

    counts["boxes"] = counts.get("boxes", 0) + len(fr.person_ids)
    clouds = [np.asarray(p, np.float64).reshape(-1, 3) for p in fr.person_points]
    clouds = [c[np.isfinite(c).all(1)] for c in clouds]
    keep = [k for k, c in enumerate(clouds) if len(c) >= data_cfg.min_points]
    rest = [k for k in range(len(clouds)) if k not in keep]
    det_all = np.asarray(det2d, np.float64)
    samples = []
    if keep:
        samples, _ = person_samples(fr.points, list(fr.cameras), det_all[keep],
                                    person_points=[clouds[k] for k in keep],
                                    person_ids=[int(fr.person_ids[k]) for k in keep], enlarge=data_cfg.crop_enlarge,
                                    frame_index=int(fr.index), crop_scene=bool(fr.meta.get("scene_cloud")))
    if place_by_2d and rest:   # no cloud to place the cube: the 2D poses' triangulation does
        placed, _ = person_samples(None, list(fr.cameras), det_all[rest], person_points=[np.zeros((0, 3))] * len(rest),
                                   person_ids=[int(fr.person_ids[k]) for k in rest], frame_index=int(fr.index))
        counts["placed_by_2d"] = counts.get("placed_by_2d", 0) + sum(s is not None for s in placed)
        counts["unplaced"] = counts.get("unplaced", 0) + sum(s is None for s in placed)
        keep, samples = keep + [k for k, s in zip(rest, placed) if s is not None], samples + [s for s in placed if s]
    else:
        counts["few_points"] = counts.get("few_points", 0) + len(rest)
    if not keep:
        return []
    views = _seen(det_all[keep], data_cfg.association.min_keypoints).sum(-1)
    out = []
    for k, s in enumerate(samples):
        if views[k] < max(data_cfg.min_views, 1):
            counts["no_detections"] = counts.get("no_detections", 0) + 1
            continue
        s.joints15 = None
        s.meta = {**(s.meta or {}), "views": int(views[k])}
        out.append(s)
    return out


def pooled_detections(det2d, min_keypoints: int) -> list[np.ndarray]:
    """Every view's 2D poses as one unordered list (D_v, 15, 3), person ids dropped: the input of
    pipeline.adapt.association, as the simulator's detections.parquet is."""
    det2d = np.asarray(det2d, np.float64)
    seen = _seen(det2d, min_keypoints)
    return [det2d[seen[:, v], v] for v in range(det2d.shape[1])]


def detected_samples(fr, det2d, boxes_fn, data_cfg, counts: dict) -> list:
    """Label-free samples of one frame: detector boxes linked to the pooled 2D poses (the study's
    simulated-target path, pipeline.adapt.data.frame_samples)."""
    from pipeline.adapt.data import frame_samples

    frame = SimpleNamespace(index=int(fr.index), points=fr.points, point_intensity=fr.intensity,
                            cameras=list(fr.cameras),
                            detections=pooled_detections(det2d, data_cfg.association.min_keypoints))
    out = frame_samples(frame, boxes_fn(frame), data_cfg, counts)
    for s in out:
        s.joints15 = None
    return out


def cloud_extent(folders, frames_of) -> tuple[np.ndarray, np.ndarray]:
    """x/y/z minimum and maximum over every frame's cloud of the folders (LiCamPoseFolders, by
    root in frames_of; the detector's range). Reads the clouds only."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for root, folder in folders.items():
        for f in frames_of[root]:
            pts = folder.points(f)[0]
            if len(pts):
                lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
    if not np.isfinite(lo).all():
        raise UserError(f"{next(iter(folders))}: --persons detect: no frame holds a point cloud to detect persons in")
    return lo, hi


def capture_detector(lo, hi, checkpoint=None, cluster_cfg=None):
    """PointPillars at `checkpoint` (else the clustering baseline with `cluster_cfg`, a
    DetectorConfig: --params' `detect` section, default its defaults) over an x/y range covering
    the clouds' extent [lo, hi]: the detector's own range when it covers it (the grid it was
    trained on, as the study's stages use it), else the union of the two."""
    from pipeline.detect import ClusterDetector, DetectorConfig, covering, load_detector

    det = load_detector(checkpoint) if checkpoint else ClusterDetector(cluster_cfg or DetectorConfig())
    return covering(det, ((lo[0], lo[1]), (hi[0], hi[1])))


def _persons_path(folder, frames, place_by_2d: bool) -> str:
    """clouds when any of the frames has a per-person cloud file; else detect, unless no frame
    holds a point at all and the network needs none (camera_only: each person placed by its 2D
    poses). A LiDAR-less rig's export has empty scene files, so points are counted, not files
    (only the clouds are read: the frames are loaded once, by capture_samples)."""
    if folder.person_cloud_frames & set(frames):
        return "clouds"
    if place_by_2d and not any(len(folder.points(f)[0]) for f in frames):
        return "clouds"
    return "detect"


def capture_samples(roots, data_cfg, persons: str | None = None, pose2d: str = "auto", frames=None,
                    detector_checkpoint=None, cluster_cfg=None, place_by_2d: bool = False) -> tuple[list, dict]:
    """(label-free samples, counts) of LiCamPose-layout folders (see the module docstring);
    `frames`: the frame numbers to use in every folder (None: all of them); cluster_cfg: the
    clustering baseline's DetectorConfig (capture_detector); place_by_2d: cloud_samples'."""
    from pipeline.adapt.data import detector_boxes
    from pipeline.io.licampose import LiCamPoseFolder

    roots = [Path(r) for r in roots]
    if not roots:
        raise UserError("--licampose: give at least one folder")
    if persons is not None and persons not in PERSONS:
        raise UserError(f"--persons: must be one of {', '.join(PERSONS)}, got {persons!r}")
    frames_of, folders = {}, {}
    for root in roots:   # every folder and frame checked before any work; each listed once
        folders[root] = LiCamPoseFolder(root)
        have = folders[root].frames
        if frames is None:
            frames_of[root] = have
        else:
            missing = [f for f in frames if f not in have]
            if missing:
                raise UserError(f"{root}: frame {missing[0]} not found (frames {have[0]} to {have[-1]}, "
                                f"{len(have)} in all)")
            frames_of[root] = list(frames)
    detector = None
    counts: dict = {"sequences": len(roots), "frames": 0}
    samples = []
    for root in roots:
        mode = persons
        if mode is None:   # over the folder's frames used, not from the first one
            mode = _persons_path(folders[root], frames_of[root], place_by_2d)
        boxes_fn = None
        for f in frames_of[root]:
            fr = folders[root].load(f)
            fr.joints15 = None              # labels, when a folder has them, are never used
            det2d = frame_det2d(root, fr, pose2d)
            counts["frames"] += 1
            if mode == "clouds":
                samples += cloud_samples(fr, det2d, data_cfg, counts, place_by_2d)
                continue
            if not len(fr.points):          # nothing to detect in: its 2D poses serve no one, said so
                counts["frames_without_points"] = counts.get("frames_without_points", 0) + 1
                continue
            if boxes_fn is None:            # one detector range for all folders, a background model per folder
                if detector is None:
                    detector = capture_detector(*cloud_extent(folders, frames_of), detector_checkpoint, cluster_cfg)
                boxes_fn = detector_boxes(detector)
            samples += detected_samples(fr, det2d, boxes_fn, data_cfg, counts)
        counts.setdefault("persons_from", {})[str(root)] = mode
    counts["samples"] = len(samples)
    if not samples:
        if counts.get("boxes") and counts.get("few_points") == counts["boxes"]:
            why = (f"none of its {counts['boxes']} persons has a LiDAR point cloud of at least "
                   f"pose.adapt.min_points {data_cfg.min_points} points (a fused network's cube is placed on "
                   "its LiDAR points; on a rig without LiDAR adapt the camera_only network, which is "
                   "placed by its triangulated 2D poses)")
        else:
            why = f"no person with a point cloud and 2D poses in {max(data_cfg.min_views, 1)} view(s)"
        raise UserError(f"{roots[0]}: {why} (counts {counts})")
    return samples, counts


def run_captures(checkpoint, roots, out, adapt_cfg, data_cfg, persons=None, pose2d: str = "auto",
                 frames=None, detector_checkpoint=None, torch_threads: int = 2, seed: int = 0,
                 cluster_cfg=None) -> dict:
    """Adapt `checkpoint` on the folders' persons into `out`; returns the log (also written)."""
    from pipeline.adapt.data import target_subset
    from pipeline.adapt.loop import adapt, views_per_joint
    from pipeline.cli import check_output_path
    from pipeline.pose.train import load_estimator
    from pipeline.threads import torch_threads as threads

    if not Path(checkpoint).is_file():
        raise UserError(f"--checkpoint: {checkpoint} not found")
    out = check_output_path(out, "--out")           # before any work, not after the first epoch
    if out.exists() and out.resolve() == Path(checkpoint).resolve():
        raise UserError(f"--out {out}: is the --checkpoint itself; write the adapted network to a new file")
    modality = load_estimator(checkpoint).model_cfg.modality
    if modality == "lidar_only":
        raise UserError(f"{checkpoint}: a lidar_only network cannot adapt (the 2D loss needs camera input); "
                        "use the fused or camera_only checkpoint")
    with threads(torch_threads):
        samples, counts = capture_samples(roots, data_cfg, persons, pose2d, frames, detector_checkpoint,
                                          cluster_cfg, place_by_2d=modality == "camera_only")
        samples = target_subset(samples, data_cfg.max_persons, seed)
        counts["used"] = len(samples)
        # how many views the 2D term averages over: under 3 the adaptation mostly did not help
        # (docs/adapt.md, "How many views"); adapt() warns, the log keeps the figure
        counts["views_per_joint"] = round(views_per_joint(samples), 2)
        _, history = adapt(samples, checkpoint, out, adapt_cfg)
    log = {"checkpoint": str(checkpoint), "folders": [str(r) for r in roots], "pose2d": pose2d,
           **counts, "history": history}
    write_json_atomic(log_path(out), log, indent=1)
    return log


def log_path(out) -> Path:
    p = Path(out)
    return p.with_name(p.stem + "_log.json")


@cli_entry
def main(argv=None):
    from dataclasses import replace

    from pipeline.adapt.loop import kept_weights
    from pipeline.adapt.stage import AdaptStageConfig, load_configs
    from pipeline.cli import parse_frames

    ap = argparse.ArgumentParser(prog="python -m pipeline.captures", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="pretrained pose checkpoint (fused or camera_only)")
    ap.add_argument("--licampose", nargs="+", required=True, help="LiCamPose-layout folders, one sequence each")
    ap.add_argument("--out", required=True, help="the adapted checkpoint (resumed when it exists)")
    ap.add_argument("--params", default=None,
                    help="params.yaml whose pose.adapt section sets epochs, lr, loss, ... and whose detect "
                         "section configures the clustering baseline of --persons detect (default: the defaults)")
    ap.add_argument("--persons", choices=PERSONS, default=None,
                    help="clouds (per-person clouds; default when present) or detect (detector + association)")
    ap.add_argument("--pose2d", choices=("auto", "provided", "estimator", "estimate"), default="auto",
                    help="2D poses: the folder's (provided), those plus BlazePose where missing (auto), "
                         "BlazePose for everyone (estimator; also spelt estimate)")
    ap.add_argument("--detector", default=None, help="PointPillars checkpoint for --persons detect "
                                                     "(default: the clustering baseline)")
    ap.add_argument("--frames", default=None, help="frame numbers in every folder, e.g. 0-99 (default: all)")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=None)
    args = ap.parse_args(argv)
    if args.params:
        from pipeline.detect.stage import load_params as detect_params

        pose_cfg, cfg = load_configs(args.params)
        enlarge, n_threads = pose_cfg.crop_enlarge, pose_cfg.torch_threads
        cluster_cfg = detect_params(args.params)     # validated up front, whichever detector runs
    else:
        cfg, enlarge, n_threads, cluster_cfg = AdaptStageConfig(), 0.2, 2, None
    try:
        if args.epochs is not None or args.seed is not None:
            cfg = replace(cfg, epochs=cfg.epochs if args.epochs is None else args.epochs,
                          seed=cfg.seed if args.seed is None else args.seed)
    except ValueError as e:
        raise UserError(f"--epochs/--seed: {e}") from None
    log = run_captures(args.checkpoint, args.licampose, args.out, cfg.adapt_config(), cfg.data_config(enlarge),
                       persons=args.persons, pose2d=args.pose2d, frames=parse_frames(args.frames),
                       detector_checkpoint=args.detector, torch_threads=n_threads, seed=cfg.seed,
                       cluster_cfg=cluster_cfg)
    last = log["history"][-1]
    skipped = [f"{log.get('no_detections', 0)} without 2D poses, {log.get('few_points', 0)} with too few "
               "points skipped"]
    if "placed_by_2d" in log:
        skipped.append(f"{log['placed_by_2d']} placed by their triangulated 2D poses, "
                       f"{log.get('unplaced', 0)} not placeable")
    if log.get("frames_without_points"):
        skipped.append(f"{log['frames_without_points']} frame(s) without any point cloud to detect persons in")
    if log["samples"] > log["used"]:
        skipped.append(f"{log['samples'] - log['used']} left out by the seeded subset of pose.adapt.max_persons")
    kept = kept_weights(last.get("selected_epoch", last["epoch"]), last.get("selected_alpha", 1.0))
    modes = sorted(set(log["persons_from"].values()))
    print(f"adapt: {log['used']} persons (from {' / '.join(modes)}) of {log['frames']} frames in "
          f"{log['sequences']} folder(s)"
          f" ({'; '.join(skipped)}; a detected joint in {log['views_per_joint']:.1f} views on average); "
          f"epoch {last['epoch'] + 1}: {last['kept_pseudo_labels']} pseudo-labels kept, "
          f"mean max entropy {last['mean_max_entropy']:.2f}; weights kept: {kept} "
          f"(pose.adapt.select {cfg.select}) -> {args.out}")


if __name__ == "__main__":
    main()
