"""The report's charts, each a function of already-parsed metrics that returns PNG bytes.

Reproducible bytes: figures are built on matplotlib's object API (no pyplot global state), drawn
by the Agg backend with fixed sizes, DPI and style, and saved with the PNG `Software` text chunk
removed, so the same inputs give byte-identical PNGs (and so an identical HTML, which embeds them)
on the same matplotlib/freetype versions. PNG rather than SVG: no `svg.hashsalt` ids, smaller HTML.
"""
from __future__ import annotations

import io

import numpy as np

DPI = 100
METHOD_LABELS = {"fused": "fused (RGB + LiDAR)", "camera_only": "camera only", "lidar_only": "LiDAR only",
                 "dlt": "DLT triangulation", "pointpillars": "PointPillars", "cluster": "clustering baseline",
                 "direct": "direct transfer", "adapted": "adapted"}
COLORS = {"fused": "tab:blue", "camera_only": "tab:orange", "lidar_only": "tab:green", "dlt": "tab:gray",
          "pointpillars": "tab:blue", "cluster": "tab:red", "direct": "tab:red", "adapted": "tab:blue"}


def _figure(width: float, height: float, ncols: int = 1, nrows: int = 1):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    with matplotlib.rc_context({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3}):
        fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes.ravel()


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def image_png(img) -> bytes:
    """A PIL image as PNG bytes (PIL writes no time or software chunk by default)."""
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def label(key: str) -> str:
    return METHOD_LABELS.get(key, key)


def pr_curves(curves: dict) -> bytes:
    """curves {(method, iou, mode): (recall, precision)} -> one panel per IoU threshold."""
    ious = sorted({k[1] for k in curves})
    fig, axes = _figure(4.0 * len(ious), 3.4, ncols=len(ious))
    for ax, iou in zip(axes, ious):
        for (method, i, mode), (r, p) in sorted(curves.items()):
            if i != iou:
                continue
            ax.plot(r, p, color=COLORS.get(method), linestyle="-" if mode == "3d" else "--",
                    label=f"{label(method)}, {mode}")
        ax.set(xlim=(0, 1.02), ylim=(0, 1.02), xlabel="recall", ylabel="precision",
               title=f"IoU {float(iou):.2f}")
        ax.legend(loc="lower left", fontsize=7)
    return _png(fig)


def per_joint_bars(rigs: dict) -> bytes:
    """rigs {rig title: {method: {joint: mpjpe}}} -> grouped horizontal bars, one panel per rig."""
    fig, axes = _figure(4.6 * len(rigs), 5.2, ncols=len(rigs))
    for ax, (title, methods) in zip(axes, rigs.items()):
        joints = list(next(iter(methods.values())))
        y = np.arange(len(joints))
        h = 0.8 / max(1, len(methods))
        for k, (m, vals) in enumerate(methods.items()):
            ax.barh(y + (k - (len(methods) - 1) / 2) * h, [vals.get(j, np.nan) for j in joints], height=h,
                    color=COLORS.get(m), label=label(m))
        ax.set_yticks(y, joints)
        ax.invert_yaxis()
        ax.set(xlabel="MPJPE (mm)", title=title)
        ax.legend(fontsize=7, loc="lower right")
    return _png(fig)


def entropy_scatter(panels: dict, threshold: float | None, lam: float | None) -> bytes:
    """panels {variant: {model: (max_entropy[], mpjpe[], rho)}} -> one scatter per variant, with
    the L3D gate (max entropy < threshold) as a vertical line."""
    fig, axes = _figure(4.2 * len(panels), 3.6, ncols=len(panels))
    for ax, (variant, models) in zip(axes, panels.items()):
        for model, (h, err, rho) in models.items():
            rho_text = "n/a" if rho is None or not np.isfinite(rho) else f"{rho:.2f}"
            ax.scatter(h, err, s=12, alpha=0.7, color=COLORS.get(model),
                       label=f"{label(model)} (Spearman rho {rho_text})")
        if threshold is not None:
            ax.axvline(threshold, color="k", linestyle=":", label=f"gate lambda={lam:g} ({threshold:.2f} nats)")
        ax.set(xlabel="max joint entropy (nats)", ylabel="person MPJPE (mm)", title=label(variant))
        ax.legend(fontsize=7)
    return _png(fig)


def lambda_curves(series: dict, lam: float | None) -> bytes:
    """series {(variant, model): (lambda[], kept_fraction[], kept_mpjpe[])} -> two panels."""
    fig, (a, b) = _figure(8.4, 3.4, ncols=2)
    for (variant, model), (lams, frac, err) in sorted(series.items()):
        style = dict(color=COLORS.get(model), linestyle="-" if variant == "fused" else "--", marker="o",
                     markersize=3, label=f"{label(variant)}, {label(model)}")
        a.plot(lams, frac, **style)
        b.plot(lams, [np.nan if e is None else e for e in err], **style)
    for ax in (a, b):
        if lam is not None:
            ax.axvline(lam, color="k", linestyle=":")
        ax.set_xlabel("lambda (nats at 64^3, scaled to the grid)")
    a.set(ylabel="fraction of persons kept", ylim=(-0.02, 1.02), title="persons below the gate")
    b.set(ylabel="MPJPE of kept persons (mm)", title="error of the kept persons")
    a.legend(fontsize=7)
    return _png(fig)


def epoch_curves(series: dict) -> bytes:
    """series {variant: {"epoch": [], "kept": [] (fraction), "entropy": [], "mpjpe": [] or None}}."""
    with_mpjpe = any(s.get("mpjpe") for s in series.values())
    n = 3 if with_mpjpe else 2
    fig, axes = _figure(3.6 * n, 3.2, ncols=n)
    for variant, s in series.items():
        style = dict(color=COLORS.get(variant), marker="o", markersize=3, label=label(variant))
        axes[0].plot(s["epoch"], s["kept"], **style)
        axes[1].plot(s["epoch"], s["entropy"], **style)
        if with_mpjpe and s.get("mpjpe"):
            axes[2].plot(s["epoch"], [np.nan if m is None else m for m in s["mpjpe"]], **style)
    from matplotlib.ticker import MaxNLocator

    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0].set(xlabel="adaptation epoch", ylabel="pseudo-labels kept (fraction)", ylim=(-0.02, 1.02),
                title="pseudo-labels passing the gate")
    axes[1].set(xlabel="adaptation epoch", ylabel="mean max joint entropy (nats)", title="entropy")
    if with_mpjpe:
        axes[2].set(xlabel="adaptation epoch", ylabel="target test MPJPE (mm)", title="test error")
    axes[0].legend(fontsize=7)
    return _png(fig)
