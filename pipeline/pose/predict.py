"""Batched prediction for PersonSamples, optionally with test-time augmentation (TTA).

    from pipeline.pose.predict import predict, predict_many
    joints, entropy = predict(estimator, samples, tta_views=8)

TTA: the network sees each person `tta_views` times, each time in a different pose of the cube
relative to the world: rotated about the vertical axis through the cube centre by k * 360 / n
degrees (the rotation the training augmentation draws from) and shifted by a sub-voxel offset
(k-th point of the Halton sequence in bases 2, 3, 5, in voxels). The predictions are mapped back
to the world and averaged. Why it helps: the LiDAR occupancy snaps each point to its nearest node
and the heatmaps are read at the nodes, so one view of the person carries a quantisation error of
up to half a voxel (31 mm at 32^3) that differs from view to view; the mean of views with
different node placements cancels much of it (measured in docs/pose.md, "Test-time
augmentation"). View 0 is the untransformed cube, so tta_views=1 is plain prediction. Entropy is
the mean over the views. The cost is tta_views forward passes.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from pipeline.pose.orient import facing_groups, facing_source, view_angles
from pipeline.pose.samples import PersonSample, encode_batch, rotate_sample_z
from sim.geometry import rotation_z


def _halton(index: int, base: int) -> float:
    f, r = 1.0, 0.0
    while index > 0:
        f /= base
        r += f * (index % base)
        index //= base
    return r


def tta_transforms(n: int) -> list[tuple[float, np.ndarray]]:
    """(angle radians, shift in voxels (3,)) for each of the n test-time views; view 0 is (0, 0)."""
    if int(n) < 1:
        raise ValueError(f"tta_views: must be >= 1, got {n}")
    return [(2 * np.pi * k / n, np.array([_halton(k, 2), _halton(k, 3), _halton(k, 5)]))
            for k in range(int(n))]


def _view(sample: PersonSample, angle: float, shift: np.ndarray) -> PersonSample:
    """The sample with its cube shifted by `shift` metres, then the world rotated by `angle` about
    the vertical through the original centre (so view predictions map back with one rotation)."""
    if angle == 0.0 and not shift.any():
        return sample
    moved = dataclasses.replace(sample, center=np.asarray(sample.center, np.float64) + shift)
    return rotate_sample_z(moved, angle, pivot=sample.center)


def predict_many(estimators: dict, samples: list[PersonSample], batch_size: int = 16,
                 tta_views: int = 1) -> dict:
    """{name: (joints (N, K, 3) world metres, entropy (N, K))} for several estimators sharing one
    cube config: each batch (and TTA view) is encoded once, with the inputs any of them needs."""
    return predict_many_views(estimators, samples, batch_size, tta_views)[0]


def predict_many_views(estimators: dict, samples: list[PersonSample], batch_size: int = 16,
                       tta_views: int = 1, encodings: dict | None = None) -> tuple[dict, dict]:
    """(the tta_views average, the first view alone), each as predict_many's. The first view is
    the plain one, so it equals predict_many(..., tta_views=1) bit for bit: evaluations report the
    one-view figure beside the averaged one without a second pass (tested).

    `encodings`: a dict the caller keeps between calls on the same samples, batch size and kinds
    of estimator (the adaptation's pseudo-label bank, refreshed every epoch): each batch's encoded
    inputs are stored in it on the first call and reused after, so later calls run the networks
    only (the encoding is most of a prediction's cost on CPU; the results are bit-identical)."""
    ests = list(estimators.values())
    cube = ests[0].cube_cfg
    if any(e.cube_cfg != cube for e in ests):
        raise ValueError("estimators: all must use the same cube config to share encodings")
    groups = facing_groups(cube, {k: e.uses_camera for k, e in estimators.items()})
    if len(groups) > 1:
        # models whose facings come from different inputs are turned differently: their own views
        out, first = {}, {}
        for group in groups:
            cache = None if encodings is None else encodings.setdefault(tuple(sorted(group)), {})
            o, f = predict_many_views({k: estimators[k] for k in group}, samples, batch_size, tta_views, cache)
            out.update(o)
            first.update(f)
        return {k: out[k] for k in estimators}, {k: first[k] for k in estimators}
    lidar = any(e.uses_lidar for e in ests)
    camera = any(e.uses_camera for e in ests)
    K = ests[0].model_cfg.num_joints
    views = tta_transforms(tta_views)
    out = {k: ([], []) for k in estimators}
    first = {k: ([], []) for k in estimators}
    with torch.no_grad():
        for b in range(0, len(samples), batch_size):
            batch = samples[b:b + batch_size]
            sums = {k: (np.zeros((len(batch), K, 3)), np.zeros((len(batch), K))) for k in estimators}
            pivots = np.stack([np.asarray(s.center, np.float64) for s in batch])[:, None, :]
            # per sample: world axes -> the views' own angles; cube.orient facing -> around the facing
            angles = view_angles(batch, cube, len(views), facing_source(camera))
            for view, ((_, shift), view_angle) in enumerate(zip(views, angles)):
                key = (b, view, len(samples), batch_size, lidar, camera)
                t = None if encodings is None else encodings.get(key)
                if t is None:
                    t = encode_batch([_view(s, a, shift * cube.spacing) for s, a in zip(batch, view_angle)],
                                     cube, lidar=lidar, camera=camera, num_joints=K)
                    if encodings is not None:
                        encodings[key] = {k: t[k] for k in ("occupancy", "heatmaps", "center")}
                Rz = np.stack([rotation_z(a) for a in view_angle])
                for name, est in estimators.items():
                    j, h = est.eval()(t["occupancy"], t["heatmaps"], t["center"])
                    # inverse of rotate_sample_z's (X - c) @ Rz.T + c
                    back = (j.numpy().astype(np.float64) - pivots) @ Rz + pivots
                    sums[name][0][:] += back
                    sums[name][1][:] += h.numpy()
                    if view == 0:   # what a one-view pass computes: 0 + back, divided by 1
                        first[name][0].append(np.zeros_like(back) + back)
                        first[name][1].append((np.zeros(h.shape) + h.numpy()).astype(np.float32))
            for name in estimators:
                out[name][0].append(sums[name][0] / len(views))
                out[name][1].append((sums[name][1] / len(views)).astype(np.float32))
    if not samples:
        empty = {k: (np.zeros((0, K, 3)), np.zeros((0, K), np.float32)) for k in estimators}
        return empty, dict(empty)
    join = lambda d: {k: (np.concatenate(j), np.concatenate(h)) for k, (j, h) in d.items()}   # noqa: E731
    return join(out), join(first)


def predict(estimator, samples: list[PersonSample], batch_size: int = 16, tta_views: int = 1):
    """(joints (N, K, 3), entropy (N, K)) for one estimator (see predict_many)."""
    return predict_many({"model": estimator}, samples, batch_size, tta_views)["model"]
