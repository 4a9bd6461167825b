"""The 2D estimator against a simulated dataset's labels (rendered images, ground-truth boxes).

    python -m pipeline.pose2d.sim_eval DATASET [--frames 2]

Prints pose2d_mean_px_vs_labels and pose2d_pck10_vs_labels (PCK at 0.1 of the label pose's box
diagonal, over the joints that are in the image, full-resolution pixels), the same without the
neck (datasets written before the project's one neck, the shoulder midpoint, have their neck label
~0.05 box diagonals above it; docs/dataset.md "Joints"), and the detections' own figures (the noise
model) for comparison.
"""
from __future__ import annotations

import argparse

import numpy as np

from sim.errors import UserError, cli_entry
from sim.skeleton import J15


def label_poses(fr) -> np.ndarray:
    """(P, V, 15, 3) [u, v, 1] for the label joints inside the image, [NaN, NaN, 0] elsewhere."""
    ref = np.concatenate([fr.joints2d, fr.in_image[..., None].astype(np.float64)], axis=-1)
    ref[~fr.in_image] = [np.nan, np.nan, 0.0]
    return ref


def evaluate(ds, frames, estimator) -> dict:
    from pipeline.pose2d.compare import compare_2d
    from pipeline.pose2d.source import estimate_sim_frame

    est_all, ref_all, noise_all = [], [], []
    for i in frames:
        fr = ds.frame(i, labels=True)
        res = estimate_sim_frame(estimator, fr)
        est_all.append(res.det2d.reshape(-1, 15, 3))
        ref_all.append(label_poses(fr).reshape(-1, 15, 3))
        noise_all.append(fr.det2d.reshape(-1, 15, 3))
    est, ref, noise = (np.concatenate(a) for a in (est_all, ref_all, noise_all))
    no_neck = ref.copy()
    no_neck[:, J15["neck"]] = [np.nan, np.nan, 0.0]
    out = {}
    for name, e in (("", est), ("noise_model_", noise)):
        c = compare_2d(e, ref)
        c2 = compare_2d(e, no_neck)
        out.update({f"pose2d_{name}mean_px_vs_labels": c["mean_px"], f"pose2d_{name}pck10_vs_labels": c["pck10"],
                    f"pose2d_{name}pck10_vs_labels_without_neck": c2["pck10"]})
        if not name:
            out["pose2d_views_compared"] = c["views"]
            out["pose2d_views_dropped"] = c["views_dropped"]
    return out


@cli_entry
def main(argv=None) -> None:
    from pipeline.pose2d.estimator import BlazePoseEstimator
    from sim.dataset import SimDataset

    ap = argparse.ArgumentParser(prog="python -m pipeline.pose2d.sim_eval", description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--frames", type=int, default=2, help="first N frames")
    args = ap.parse_args(argv)
    ds = SimDataset(args.dataset)
    if not ds.meta.get("images", False):
        raise UserError(f"{args.dataset}: written without images (render.enabled=false); nothing to estimate on")
    n = min(args.frames, len(ds))
    figures = evaluate(ds, range(n), BlazePoseEstimator())
    print(f"frames: {n}, image scale {ds.rig.image_scale}")
    for k, v in figures.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
