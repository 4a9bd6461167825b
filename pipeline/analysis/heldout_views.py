"""Does the held-out view tell, without labels, whether the adaptation helped? The evidence behind
pose.adapt.select (docs/adapt.md, "Held-out views").

    python -m pipeline.analysis.heldout_views --params params.yaml [--rig NAME ...] [--variant fused]

Per target rig: the study's label-free adaptation persons (pipeline.adapt.stage.adapt_data), the
variant adapted from the study's pretrained checkpoint with the study's settings and
`pose.adapt.heldout_fraction` (the views adapt() holds out: pipeline.adapt.validation), and after
every epoch (and before the first) the held-out error at several per-joint caps, beside the MPJPE
of the labelled test persons (one view; labels read only to score). For each cap, the epoch (0 =
the pretrained weights) the selection would keep and its MPJPE, against the last epoch's (the
paper's) and the best of the two. Without --rig: the params' own target (pose.adapt.target_data,
test_data); with --rig NAME (a conf/rig option, repeatable): five adaptation sequences (seeds
2000-2004) and a test sequence (seed 3000) of 20 frames of that rig are simulated first (no images,
in a temporary folder removed afterwards), as the study's target splits are. The adaptation's
training does not depend on `select`, so the default cap's row is what the adapt stage keeps.
Writes --out (default metrics/heldout_views.json); checkpoints in a temporary folder. `--summarise
FILE` recomputes the selections and the summary of a written result from its rows.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry

CAPS = (0.01, 0.02, 0.03, 0.05, 0.1, float("inf"))
ADAPT_SEEDS, TEST_SEED, FRAMES = (2000, 2001, 2002, 2003, 2004), 3000, 20


def _mpjpe(joints, gt) -> float:
    return round(float(1000 * np.nanmean(np.linalg.norm(joints - gt, axis=-1))), 2)


def run_target(pose_cfg, cfg, variant: str, work: Path, name: str) -> dict:
    from pipeline.adapt.loop import adapt, pseudo_labels
    from pipeline.adapt.stage import _detector, _open, adapt_data, test_samples
    from pipeline.adapt.validation import heldout_error, hold_out_views
    from pipeline.pose.predict import predict_many
    from pipeline.pose.train import load_estimator

    pretrained = Path(pose_cfg.out_dir) / f"{variant}.pt"
    if not pretrained.is_file():
        raise UserError(f"{pretrained}: pretrained checkpoint not found (run the pose pretrain stage)")
    det, _ = _detector(pose_cfg)
    samples, counts = adapt_data(pose_cfg, cfg, det)
    test, _ = test_samples(_open(cfg.test_data, "test_data"), det, pose_cfg, cfg)
    gt = np.stack([s.joints15 for s in test])
    acfg = replace(cfg.adapt_config(), select="last", progress=False)
    train, held = hold_out_views(samples, acfg.heldout_fraction, acfg.seed)   # the views adapt() holds out
    errors = lambda joints: {f"{c:g}": heldout_error(joints, held, c) for c in CAPS}   # noqa: E731
    direct = load_estimator(pretrained)
    rows = [{"epoch": 0, "test_mpjpe": _mpjpe(predict_many({"d": direct}, test)["d"][0], gt),
             "heldout": errors(pseudo_labels(direct, train)[0])}]

    def score(epoch, est, bank):
        est.eval()
        rows.append({"epoch": epoch + 1, "test_mpjpe": _mpjpe(predict_many({"a": est}, test)["a"][0], gt),
                     "heldout": errors(bank["joints"])})
        return {}

    adapt(samples, pretrained, work / f"{name}_{variant}.pt", acfg, on_epoch_end=score)
    target = {"persons": len(samples), "held_out": len(held), "test_persons": len(test), "counts": counts,
              "rows": rows}
    selections(target)
    m, kept = [r["test_mpjpe"] for r in rows], target["select"][f"{acfg.heldout_cap:g}"]["epoch"]
    print(f"heldout_views: {name}: {len(held)} of {len(samples)} persons with a view held out; test MPJPE "
          f"per epoch {m}; at cap {acfg.heldout_cap:g} keeps epoch {kept}", flush=True)
    return target


def selections(target: dict) -> None:
    """Per cap, the epoch (0 = the pretrained weights) the selection keeps and its test MPJPE, as
    adapt() chooses: the lowest held-out error, ties to the earliest; without any held-out view the
    pretrained weights. Beside them the last epoch's MPJPE and the better of the two."""
    m = [r["test_mpjpe"] for r in target["rows"]]
    target["select"] = {}
    for c in CAPS:
        e = [r["heldout"][f"{c:g}"] for r in target["rows"]]
        k = 0 if e[0] is None else int(np.argmin(e))
        target["select"][f"{c:g}"] = {"epoch": k, "test_mpjpe": m[k]}
    target["last_mpjpe"], target["best_of_pretrained_and_last"] = m[-1], min(m[0], m[-1])


def summary(targets: dict) -> dict:
    """Per cap, over the targets: how often the selection kept the better of the pretrained and
    the last epoch's weights, and the sum of its MPJPE above that better one (mm)."""
    out = {}
    for c in CAPS:
        keep = [t["select"][f"{c:g}"]["test_mpjpe"] for t in targets.values()]
        best = [t["best_of_pretrained_and_last"] for t in targets.values()]
        out[f"{c:g}"] = {"targets": len(keep), "excess_mm": round(float(np.sum(np.subtract(keep, best))), 2),
                         "at_or_below_best": int(np.sum(np.less_equal(keep, best)))}
    out["last_epoch_excess_mm"] = round(float(sum(t["last_mpjpe"] - t["best_of_pretrained_and_last"]
                                                  for t in targets.values())), 2)
    return out


def run(params: str, rigs: list[str], variant: str = "fused") -> dict:
    from pipeline.adapt.stage import load_configs
    from pipeline.analysis.views import simulated_sequence
    from pipeline.threads import torch_threads

    pose_cfg, cfg = load_configs(params)
    targets = {}
    with tempfile.TemporaryDirectory(prefix="heldout_views_") as tmp, torch_threads(pose_cfg.torch_threads):
        work = Path(tmp)
        if not rigs:
            targets["params"] = run_target(pose_cfg, cfg, variant, work, "params")
        for rig in rigs:
            adapt_paths = [str(simulated_sequence(rig, work / rig / f"adapt_{s}", s, FRAMES)) for s in ADAPT_SEEDS]
            test_path = str(simulated_sequence(rig, work / rig / "test", TEST_SEED, FRAMES))
            targets[rig] = run_target(pose_cfg, replace(cfg, target_data=adapt_paths, test_data=test_path),
                                      variant, work, rig)
    return {"variant": variant, "heldout_fraction": cfg.heldout_fraction, "default_cap": cfg.heldout_cap,
            "targets": targets, "summary": summary(targets)}


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.heldout_views", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--rig", action="append", default=[], metavar="NAME",
                    help="a conf/rig option to simulate the target splits of (repeatable)")
    ap.add_argument("--variant", default="fused", choices=["fused", "camera_only"])
    ap.add_argument("--out", default="metrics/heldout_views.json")
    ap.add_argument("--summarise", metavar="FILE", default=None,
                    help="recompute the selections and the summary of a written result FILE (its rows, the "
                         "measurements, unchanged) into --out, adapting nothing")
    a = ap.parse_args(argv)
    if a.summarise:
        try:
            result = json.loads(Path(a.summarise).read_text())
            for t in result["targets"].values():
                selections(t)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise UserError(f"--summarise {a.summarise}: not a result of this command ({e})") from None
        result["summary"] = summary(result["targets"])
    else:
        result = run(a.params, a.rig, a.variant)
    write_json_atomic(a.out, result)
    print(json.dumps(result["summary"]))


if __name__ == "__main__":
    main()
