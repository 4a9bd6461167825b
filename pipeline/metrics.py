"""3D pose error metrics in millimetres: MPJPE, root-relative MPJPE and PA-MPJPE.

Inputs are joint positions in metres, shaped (N, J, 3) (or (J, 3) for one pose). Joints whose ground
truth or prediction is not finite are left out of every mean (a missing label is not an error of 0),
and left out of the Procrustes fit.
"""
from __future__ import annotations

import numpy as np

from sim.skeleton import JOINTS15, ROOT15

M_TO_MM = 1000.0


def _as_batch(pred, gt) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.ndim == 2:
        pred, gt = pred[None], gt[None]
    if pred.shape != gt.shape or pred.ndim != 3 or pred.shape[-1] != 3:
        raise ValueError(f"pred/gt: expected matching (N, J, 3) arrays, got {pred.shape} and {gt.shape}")
    return pred, gt


def joint_errors(pred, gt) -> np.ndarray:
    """Euclidean error per pose and joint, (N, J) in mm; NaN where either side is not finite."""
    pred, gt = _as_batch(pred, gt)
    return np.linalg.norm(pred - gt, axis=-1) * M_TO_MM


def root_relative(joints: np.ndarray, root: int = ROOT15) -> np.ndarray:
    """Joints (N, J, 3) minus their root joint."""
    return joints - joints[:, root:root + 1]


def procrustes_align(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Similarity transform (scale, rotation, translation) of `pred` (J, 3) that best fits `gt`
    in least squares (Umeyama), applied to `pred`. Non-finite joints are ignored in the fit."""
    ok = np.isfinite(pred).all(-1) & np.isfinite(gt).all(-1)
    if ok.sum() < 3:
        return np.full_like(pred, np.nan)
    p, g = pred[ok], gt[ok]
    mp, mg = p.mean(0), g.mean(0)
    p0, g0 = p - mp, g - mg
    var_p = (p0 ** 2).sum()
    if var_p < 1e-12:
        return np.full_like(pred, np.nan)
    U, S, Vt = np.linalg.svd(g0.T @ p0)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt)) or 1.0  # no reflections
    R = U @ D @ Vt
    scale = (S * np.diag(D)).sum() / var_p
    return scale * (pred - mp) @ R.T + mg


def pa_joint_errors(pred, gt) -> np.ndarray:
    """Per pose and joint error after Procrustes alignment with scale, (N, J) in mm."""
    pred, gt = _as_batch(pred, gt)
    aligned = np.stack([procrustes_align(p, g) for p, g in zip(pred, gt)])
    return np.linalg.norm(aligned - gt, axis=-1) * M_TO_MM


def _nanmean(a, axis=None):
    a = np.asarray(a, dtype=np.float64)
    ok = np.isfinite(a)
    n = ok.sum(axis=axis)
    s = np.where(ok, a, 0.0).sum(axis=axis)
    return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def mpjpe(pred, gt) -> float:
    """Mean per-joint position error (mm) over all poses and joints."""
    return float(_nanmean(joint_errors(pred, gt)))


def rr_mpjpe(pred, gt, root: int = ROOT15) -> float:
    """Root-relative MPJPE (mm): both poses translated so that their root joints coincide."""
    pred, gt = _as_batch(pred, gt)
    return float(_nanmean(joint_errors(root_relative(pred, root), root_relative(gt, root))))


def pa_mpjpe(pred, gt) -> float:
    """Procrustes-aligned MPJPE (mm), similarity alignment per pose."""
    return float(_nanmean(pa_joint_errors(pred, gt)))


def mm_text(x) -> str:
    """A figure for the console: '12.3 mm', or 'not defined' where it is NaN (e.g. DLT on a rig
    where no joint is seen in two views; the metrics files write null)."""
    return f"{x:.1f} mm" if x is not None and np.isfinite(x) else "not defined"


def triangulated_fraction(joints) -> float:
    """Share of the joints (..., J, 3) that DLT placed (finite: seen in two views), to 4 decimals:
    DLT is scored on the joints it places, so its rows say on how many."""
    return round(float(np.isfinite(np.asarray(joints, np.float64)).all(-1).mean()), 4)


def figures_line(name: str, row: dict) -> str:
    """One console line of a method's row: MPJPE, PA-MPJPE, root-relative when the row has it, and
    the share of joints triangulated when DLT placed fewer than all."""
    line = f"{name}: MPJPE {mm_text(row['mpjpe'])}, PA-MPJPE {mm_text(row['pa_mpjpe'])}"
    if "rr_mpjpe" in row:
        line += f", root-relative {mm_text(row['rr_mpjpe'])}"
    if row.get("triangulated_fraction", 1.0) < 1.0:
        line += f" ({100 * row['triangulated_fraction']:.0f} % of the joints triangulated)"
    return line


def pose_report(pred, gt, root: int = ROOT15, joint_names=JOINTS15) -> dict:
    """All three metrics, overall and per joint: {'mpjpe': float, 'rr_mpjpe': float,
    'pa_mpjpe': float, 'per_joint': {name: {'mpjpe', 'rr_mpjpe', 'pa_mpjpe'}}, 'count': N}."""
    pred, gt = _as_batch(pred, gt)
    errs = {"mpjpe": joint_errors(pred, gt),
            "rr_mpjpe": joint_errors(root_relative(pred, root), root_relative(gt, root)),
            "pa_mpjpe": pa_joint_errors(pred, gt)}
    names = list(joint_names) if len(joint_names) == pred.shape[1] else [str(j) for j in range(pred.shape[1])]
    report = {k: float(_nanmean(v)) for k, v in errs.items()}
    report["per_joint"] = {name: {k: float(_nanmean(v[:, j])) for k, v in errs.items()}
                           for j, name in enumerate(names)}
    report["count"] = int(pred.shape[0])
    return report
