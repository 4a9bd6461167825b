"""The camera-only network on a rig without LiDAR, adapted through the captures path: how far does
it get? (docs/adapt.md, "Your own captures", a rig without LiDAR.)

    python -m pipeline.analysis.camera_only_rig --params params.yaml [--rig panoptic] [--out FILE]

The rig (a conf/rig option) is simulated with every node's LiDAR removed: five adaptation
sequences (seeds 2000-2004) and a test sequence (seed 3000) of 20 frames, no images (the 2D
detections are the simulator's), in a temporary folder. The adaptation sequences are written in
the LiCamPose layout (pipeline.io.licampose_export) and adapted as a user's captures are
(pipeline.captures: the study's camera_only checkpoint and `pose.adapt` settings; each person's
cube centred on its DLT-triangulated 2D poses, `placed_by_2d`). On the test persons, placed the
same label-free way (pipeline.pose.infer.estimate_poses without points or boxes; labels read
only to score): DLT, the pretrained network (direct transfer) and the adapted one, MPJPE and
PA-MPJPE in mm on the same persons, with the study's test-time views. Writes --out (default
metrics/camera_only_rig.json).
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry

ADAPT_SEEDS, TEST_SEED, FRAMES = (2000, 2001, 2002, 2003, 2004), 3000, 20


def without_lidar(rig: str, out, seed: int, frames: int = FRAMES) -> Path:
    """One sequence of conf/rig option `rig` with no LiDAR on any node (render=none) at `out`."""
    from pipeline.analysis.views import simulated_sequence

    return simulated_sequence(rig, out, seed, frames, lidar=False)


def score(estimator, test_path, tta_views: int) -> dict:
    """DLT and `estimator` on every labelled test person whose 2D poses place a cube."""
    from pipeline.baselines.dlt import triangulate_joints
    from pipeline.metrics import pose_report
    from pipeline.pose.infer import estimate_poses
    from sim.dataset import SimDataset

    ds = SimDataset(test_path)
    pred, dlt, gt, not_placed = [], [], [], 0
    for i in range(len(ds)):
        fr = ds.frame(i, labels=True)
        poses = estimate_poses(estimator, None, fr.cameras, fr.det2d, person_ids=fr.person_ids,
                               tta_views=tta_views)
        for p, pose in enumerate(poses):
            if not np.isfinite(pose.joints).all():
                not_placed += 1
                continue
            pred.append(pose.joints)
            dlt.append(triangulate_joints(fr.cameras, fr.det2d[p]))
            gt.append(fr.joints15[p])
    if not pred:
        raise UserError(f"{test_path}: no test person could be placed by its 2D poses")
    pred, dlt, gt = np.stack(pred), np.stack(dlt), np.stack(gt)
    full = np.isfinite(dlt).all(axis=(1, 2))     # DLT on the persons it triangulates whole

    def mm(rep) -> dict:
        return {k: round(float(rep[k]), 2) for k in ("mpjpe", "pa_mpjpe")}

    return {"persons": int(len(pred)), "not_placed": not_placed, "network": mm(pose_report(pred, gt)),
            "dlt": mm(pose_report(dlt[full], gt[full])) | {"persons": int(full.sum())},
            "network_on_dlt_persons": mm(pose_report(pred[full], gt[full]))}


def run(params: str, rig: str) -> dict:
    from pipeline.adapt.stage import load_configs
    from pipeline.captures import run_captures
    from pipeline.io.licampose_export import export
    from pipeline.pose.train import load_estimator

    pose_cfg, cfg = load_configs(params)
    checkpoint = Path(pose_cfg.out_dir) / "camera_only.pt"
    if not checkpoint.is_file():
        raise UserError(f"{checkpoint}: not found (run the pretrain stage)")
    with tempfile.TemporaryDirectory(prefix="camera_only_rig_") as tmp:
        work = Path(tmp)
        folders = []
        for s in ADAPT_SEEDS:
            export(without_lidar(rig, work / f"adapt_{s}", s, FRAMES), work / f"adapt_{s}_licampose")
            folders.append(work / f"adapt_{s}_licampose")
        test = without_lidar(rig, work / "test", TEST_SEED, FRAMES)
        out = work / "adapted" / "camera_only.pt"
        log = run_captures(checkpoint, folders, out, cfg.adapt_config(), cfg.data_config(pose_cfg.crop_enlarge),
                           pose2d="provided", torch_threads=pose_cfg.torch_threads, seed=cfg.seed)
        direct = score(load_estimator(checkpoint), test, pose_cfg.tta_views)
        adapted = score(load_estimator(out), test, pose_cfg.tta_views)
    counts = {k: log[k] for k in ("frames", "boxes", "placed_by_2d", "unplaced", "used", "views_per_joint") if k in log}
    return {"rig": rig, "lidar": "none", "checkpoint": str(checkpoint), "tta_views": pose_cfg.tta_views,
            "adapt_counts": counts, "selected_epoch": log["history"][-1].get("selected_epoch"),
            "selected_alpha": log["history"][-1].get("selected_alpha", 1.0),
            "test_persons": direct["persons"], "test_not_placed": direct["not_placed"],
            "dlt": direct["dlt"], "direct": direct["network"], "adapted": adapted["network"],
            "direct_on_dlt_persons": direct["network_on_dlt_persons"],
            "adapted_on_dlt_persons": adapted["network_on_dlt_persons"]}


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.camera_only_rig", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--rig", default="panoptic", help="a conf/rig option, simulated without its LiDAR")
    ap.add_argument("--out", default="metrics/camera_only_rig.json")
    a = ap.parse_args(argv)
    result = run(a.params, a.rig)
    write_json_atomic(a.out, result)
    print(json.dumps({k: result[k] for k in ("rig", "test_persons", "dlt", "direct", "adapted", "selected_epoch")}))


if __name__ == "__main__":
    main()
