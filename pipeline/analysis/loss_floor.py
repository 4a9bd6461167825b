"""How far the adaptation's label-free loss can carry a pose, measured on the labelled target test
persons (the persons, 2D detections and cameras of evaluate_target):

    python -m pipeline.analysis.loss_floor --params params.yaml [--run NAME] [--variant fused]
        [--starts truth,dlt,direct,adapted] [--steps 400] [--out metrics/adapt_loss_floor.json]

The adaptation minimises w2d L2D + wprior Lprior over the network's weights (its L3D pulls each
person towards the network's own earlier prediction, so it adds no evidence of its own; see
pipeline.adapt.losses). This command minimises the same two terms, with the same weights, over
each person's 15 joints directly: an ideal learner, free of any network's capacity. From each
start (the ground truth; DLT; the direct-transfer and adapted predictions of the `variant`
checkpoints) it reports the MPJPE / PA-MPJPE before and after the minimisation, and the loss of
each pose. Why: if the minimum the loss reaches from the ground truth itself lies X mm away from
it, then a network that only minimised this loss would end near X mm, whatever its size or grid;
and if the truth's loss is higher than a prediction's, the loss prefers that prediction. These
figures say what a target of the form "adapted <= k x direct" can ask of the loss (docs/adapt.md,
"What the loss can reach").

Per person, the optimiser is Adam on the joint positions (float64, cosine-decayed step from 1 cm
to 0.01 mm; a person's loss does not depend on the others', so the batch sum optimises each alone).
DLT joints seen in fewer than two views start at the centre of that person's other DLT joints
(the box centre when there are none): no label is read to start from.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry

STARTS = ("truth", "dlt", "direct", "adapted")


def label_free_loss(joints, cameras, det2d, cfg) -> dict:
    """Per-person parts (each (N,) tensor) of the adaptation's label-free terms: w2d * L2D,
    wprior * Lprior and their sum ("total"), with the adaptation's own functions."""
    from pipeline.adapt.losses import loss_2d, loss_prior

    l2d = cfg.w2d * loss_2d(joints, cameras, det2d)
    lprior = cfg.wprior * loss_prior(joints, cfg.bone_min, cfg.bone_max)
    return {"l2d": l2d, "lprior": lprior, "total": l2d + lprior}


def minimise(joints0: np.ndarray, cameras, det2d, cfg, steps: int = 400,
             lr: float = 0.01, lr_min: float = 1e-5) -> np.ndarray:
    """Joints (N, K, 3) minimising w2d L2D + wprior Lprior person by person from joints0 (finite);
    cameras: sim.geometry.CameraTensors (as pipeline.pose.samples.batch_views gives them, with
    det2d) or cameras[n] a list of sim.geometry.Camera; det2d (N, V, K, 3), NaN where missing."""
    import torch

    from sim.geometry import CameraTensors, stack_cameras

    if not np.isfinite(joints0).all():
        raise ValueError("joints0: the start must be finite (fill unseen joints first)")
    det = torch.as_tensor(det2d, dtype=torch.float64)
    cams = cameras if isinstance(cameras, CameraTensors) else \
        stack_cameras([list(c) for c in cameras], num_views=det.shape[1], dtype=torch.float64)
    x = torch.tensor(joints0, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([x], lr=lr)
    for step in range(int(steps)):
        for g in opt.param_groups:   # cosine from lr to lr_min: converges without a tolerance to tune
            g["lr"] = lr_min + 0.5 * (lr - lr_min) * (1 + math.cos(math.pi * step / max(1, steps - 1)))
        opt.zero_grad()
        label_free_loss(x, cams, det, cfg)["total"].sum().backward()
        opt.step()
    return x.detach().numpy()


def fill_unseen(joints: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """NaN joints (N, K, 3) set to the centre of the person's finite joints, else fallback[n] (3,)."""
    out = np.array(joints, np.float64)
    for n in range(len(out)):
        bad = ~np.isfinite(out[n]).all(-1)
        if bad.any():
            out[n, bad] = out[n, ~bad].mean(0) if (~bad).any() else fallback[n]
    return out


def _summary(joints, gt, loss: dict) -> dict:
    from pipeline.metrics import mpjpe, pa_mpjpe

    return {"mpjpe": round(mpjpe(joints, gt), 2), "pa_mpjpe": round(pa_mpjpe(joints, gt), 2),
            **{f"loss_{k}": round(float(v.mean()), 4) for k, v in loss.items()}}


def run(params: str, run_name: str | None = None, variant: str = "fused", starts=STARTS,
        steps: int = 400) -> dict:
    import torch

    from pipeline.adapt.stage import _detector, _open, load_configs, test_samples
    from pipeline.baselines.dlt import triangulate_joints
    from pipeline.pose.predict import predict_many
    from pipeline.pose.samples import batch_views
    from pipeline.pose.train import load_estimator
    from pipeline.threads import torch_threads

    bad = [s for s in starts if s not in STARTS]
    if bad or not starts:
        raise UserError(f"--starts: a non-empty subset of {','.join(STARTS)}, got {','.join(starts)}")
    pose, cfg = load_configs(params, run=run_name)
    checkpoints = {"direct": Path(pose.out_dir) / f"{variant}.pt", "adapted": Path(cfg.out_dir) / f"{variant}.pt"}
    for name in ("direct", "adapted"):
        if name in starts and not checkpoints[name].is_file():
            raise UserError(f"{checkpoints[name]}: checkpoint not found (the {name} start needs it; "
                            f"or leave it out of --starts)")
    with torch_threads(pose.torch_threads):
        det, source = _detector(pose)
        samples, counts = test_samples(_open(cfg.test_data, "test_data"), det, pose, cfg)
        gt = np.stack([s.joints15 for s in samples])
        cams, det_t = batch_views(samples, num_joints=gt.shape[1])
        centres = np.stack([np.asarray(s.center, np.float64) for s in samples])
        initial = {}
        if "truth" in starts:
            initial["truth"] = gt
        if "dlt" in starts:
            initial["dlt"] = fill_unseen(np.stack([triangulate_joints(s.cameras, s.det2d) for s in samples]), centres)
        models = {k: load_estimator(checkpoints[k]) for k in ("direct", "adapted") if k in starts}
        if models:   # one view, as the adaptation's per-epoch test figure
            preds = predict_many(models, samples)
            for k in models:
                initial[k] = fill_unseen(preds[k][0], centres)
        loss_of = lambda j: {k: v.detach().numpy() for k, v in   # noqa: E731
                             label_free_loss(torch.as_tensor(j, dtype=torch.float64), cams, det_t, cfg.loss).items()}
        truth_loss = loss_of(gt)["total"]
        detections = detection_error(gt, cams, det_t)
        rows = {}
        for name in [s for s in STARTS if s in initial]:
            j0 = initial[name]
            j1 = minimise(j0, cams, det_t, cfg.loss, steps=steps)
            l0, l1 = loss_of(j0), loss_of(j1)
            rows[name] = {"start": _summary(j0, gt, l0), "minimised": _summary(j1, gt, l1),
                          # the persons whose own truth costs more than this start's pose
                          "truth_loss_above_start": round(float((truth_loss > l0["total"]).mean()), 4),
                          "truth_loss_above_minimised": round(float((truth_loss > l1["total"]).mean()), 4)}
    return {"test_data": cfg.test_data, "crops": source, "variant": variant, "persons": len(samples),
            "steps": int(steps), "weights": {"w2d": cfg.loss.w2d, "wprior": cfg.loss.wprior},
            "links": counts.get("links"), "wrong_links": counts.get("wrong_links"),
            "detections_at_truth": detections, "starts": rows}


def detection_error(joints, cameras, det2d) -> dict:
    """What the 2D term is fed: per view, the median pixel distance of the linked detections
    (score > 0) to `joints` (B, K, 3) projected through the same cameras (on the truth: the 2D
    detector's error), and the mean number of views in which a person has any detection."""
    import torch

    from sim.labels import keypoints_seen
    from pipeline.adapt.losses import project_views

    uv = project_views(torch.as_tensor(np.asarray(joints), dtype=torch.float64), cameras).numpy()
    det = np.asarray(det2d, np.float64)
    seen = keypoints_seen(det) & np.isfinite(uv).all(-1)
    err = np.linalg.norm(np.nan_to_num(det[..., :2]) - np.nan_to_num(uv), axis=-1)
    return {"median_px_per_view": [round(float(np.median(err[:, v][seen[:, v]])), 2) if seen[:, v].any() else None
                                   for v in range(seen.shape[1])],
            "mean_views_per_person": round(float(seen.any(-1).sum(-1).mean()), 2)}


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.loss_floor", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--run", default=None, help="pose_runs.NAME over the pose section (as the stages' --run)")
    ap.add_argument("--variant", default="fused", choices=["fused", "camera_only"])
    ap.add_argument("--starts", default=",".join(STARTS), help=f"comma-separated subset of {','.join(STARTS)}")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--out", default="metrics/adapt_loss_floor.json")
    a = ap.parse_args(argv)
    if a.steps < 1:
        raise UserError(f"--steps: must be >= 1, got {a.steps}")
    result = run(a.params, a.run, a.variant, tuple(s for s in a.starts.split(",") if s), a.steps)
    write_json_atomic(a.out, result)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
