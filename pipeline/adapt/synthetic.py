"""A small, self-contained adaptation experiment on synthetic persons (no simulator run needed):
pretrain on a source rig, then adapt without labels to a shifted target rig and measure MPJPE
against DLT, direct transfer and a supervised oracle on held-out target persons.

    python -m pipeline.adapt.synthetic --out /tmp/adapt_synth --persons 160 --epochs 6

Source rig: 4 cameras on an 8 m circle, 2 m high, 640x480, fx 500, no distortion, 300 LiDAR points
per person. Target rig: 3 cameras on a 5 m circle, 3.5 m high looking down, 960x720, fx 700 with
barrel distortion (k1 = -0.15), 120 points per person and noisier 2D detections. The persons come
from pipeline.pose.samples.synthetic_rig_samples (different seeds for source, target adaptation
and target test).
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim.atomic import write_json_atomic
from sim.geometry import Camera


def ring(n: int, radius: float, height: float, width: int, height_px: int, fx: float, dist=None,
         phase: float = 0.0) -> list[Camera]:
    cams = []
    for v in range(n):
        a = phase + 2 * np.pi * v / n
        eye = [radius * np.cos(a), radius * np.sin(a), height]
        cams.append(Camera.look_at(eye, [0.0, 0.0, 1.0], width, height_px, fx, dist=dist, name=f"cam{v}"))
    return cams


def source_rig() -> list[Camera]:
    return ring(4, 8.0, 2.0, 640, 480, 500.0)


def target_rig() -> list[Camera]:
    return ring(3, 5.0, 3.5, 960, 720, 700.0, dist=[-0.15, 0.02, 0.0, 0.0, 0.0], phase=0.4)


def rig_samples(cameras, n: int, seed: int, n_points: int, noise_px: float, labels: bool):
    from pipeline.pose.samples import synthetic_rig_samples

    out = synthetic_rig_samples(cameras, n, seed, (-2.0, -2.0), (2.0, 2.0), n_points=n_points,
                                noise_px=noise_px)
    return out if labels else [replace(s, joints15=None) for s in out]


def main(argv=None):
    from pipeline.adapt.loop import AdaptConfig, adapt
    from pipeline.adapt.stage import entropy_analysis
    from pipeline.baselines.dlt import triangulate_joints
    from pipeline.metrics import mpjpe, pa_mpjpe
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.predict import predict
    from pipeline.pose.train import AugmentConfig, TrainConfig, fit, load_estimator
    from pipeline.pose.volume import CubeConfig

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--persons", type=int, default=160, help="source training and target adaptation persons each")
    ap.add_argument("--test", type=int, default=60)
    ap.add_argument("--grid", type=int, default=32)
    ap.add_argument("--width", type=int, default=16)
    ap.add_argument("--pretrain-epochs", type=int, default=8)
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--modality", default="fused")
    ap.add_argument("--lr-schedule", default="constant", choices=["constant", "cosine"],
                    help="constant: the figures in docs/adapt.md (measured before the stage's default became cosine)")
    ap.add_argument("--terms", default="2d,3d,prior")
    ap.add_argument("--oracle", action="store_true", help="also train a supervised oracle on the target")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cube = CubeConfig(grid=args.grid)
    model = PoseModelConfig(modality=args.modality, width=args.width)
    tcfg = TrainConfig(epochs=args.pretrain_epochs, batch_size=8, lr=1e-3, progress=False)
    src_cams, tgt_cams = source_rig(), target_rig()
    t0 = time.time()
    src = rig_samples(src_cams, args.persons, 1, 300, 2.0, labels=True)
    fit(src, out / "pretrained.pt", model, cube, tcfg, AugmentConfig())
    t_pre = time.time() - t0
    tgt_unlabelled = rig_samples(tgt_cams, args.persons, 2, 120, 4.0, labels=False)
    test = rig_samples(tgt_cams, args.test, 3, 120, 4.0, labels=True)
    gt = np.stack([s.joints15 for s in test])

    entropy = {}

    def score(est, name=None):
        j, h = predict(est, test)
        if name:
            entropy[name] = entropy_analysis(j, h, gt, args.grid)
        return {"mpjpe": round(mpjpe(j, gt), 2), "pa_mpjpe": round(pa_mpjpe(j, gt), 2),
                "mean_max_entropy": round(float(h.max(-1).mean()), 3)}

    def per_epoch(epoch, est, bank):
        return {"test_mpjpe": score(est)["mpjpe"]}

    result = {"target": {}}
    dlt = np.stack([triangulate_joints(s.cameras, s.det2d) for s in test])
    result["target"]["dlt"] = {"mpjpe": round(mpjpe(dlt, gt), 2), "pa_mpjpe": round(pa_mpjpe(dlt, gt), 2)}
    result["target"]["direct"] = score(load_estimator(out / "pretrained.pt"), "direct")
    t1 = time.time()
    acfg = AdaptConfig(epochs=args.epochs, lr=args.lr, lr_schedule=args.lr_schedule, terms=args.terms.split(","),
                       progress=False)
    est, hist = adapt(tgt_unlabelled, out / "pretrained.pt", out / "adapted.pt", acfg, on_epoch_end=per_epoch)
    t_adapt = time.time() - t1
    result["target"]["adapted"] = score(est, "adapted")
    if args.oracle:
        tgt_labelled = rig_samples(tgt_cams, args.persons, 2, 120, 4.0, labels=True)
        oracle = fit(tgt_labelled, out / "oracle.pt", model, cube, tcfg, AugmentConfig())[0]
        result["target"]["oracle"] = score(oracle.eval())
    result["history"] = hist
    result["entropy"] = entropy
    result["config"] = {**vars(args), "pretrain_s": round(t_pre, 1), "adapt_s": round(t_adapt, 1)}
    write_json_atomic(out / "adapt.json", result, indent=1)   # atomic; an undefined figure is null
    print(json.dumps(result["target"], indent=1))
    print("Spearman(max entropy, MPJPE):", {k: v["spearman_max_entropy_vs_mpjpe"] for k, v in entropy.items()})
    print("per epoch test MPJPE:", [h["test_mpjpe"] for h in hist], "kept:", [h["kept_pseudo_labels"] for h in hist])


if __name__ == "__main__":
    main()
