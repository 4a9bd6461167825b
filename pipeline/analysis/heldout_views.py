"""Does the held-out view tell, without labels, whether the adaptation helped? The evidence behind
pose.adapt.select (docs/adapt.md, "Held-out views").

    python -m pipeline.analysis.heldout_views --params params.yaml [--rig NAME ...] [--variant fused]
                                              [--tta-views 8]

Per target rig: the study's label-free adaptation persons (pipeline.adapt.stage.adapt_data), the
variant adapted from the study's pretrained checkpoint with the study's settings and
`pose.adapt.heldout_fraction` (the views adapt() holds out: pipeline.adapt.validation), and after
every epoch (and before the first) the held-out error at several per-joint caps, beside the MPJPE
of the labelled test persons (one view; labels read only to score). For each cap, the epoch (0 =
the pretrained weights) the selection would keep and its MPJPE, against the last epoch's (the
paper's) and the best of the two. `--tta-views N` scores every epoch also as the study evaluates
(N test-time views: pose.tta_views): the test MPJPE so, and the held-out error of the held-out
persons so predicted (from the views kept), and compares the one-view score's choice (adapt()'s)
with that score's (`select_tta`, `summary.tta`). Without --rig: the params' own target (pose.adapt.target_data,
test_data); with --rig NAME (a conf/rig option, repeatable): five adaptation sequences (seeds
2000-2004) and a test sequence (seed 3000) of 20 frames of that rig are simulated first (no images,
in a temporary folder removed afterwards), as the study's target splits are. The adaptation's
training does not depend on `select`, so the default cap's row is what the adapt stage keeps.
Writes --out (default metrics/heldout_views.json); checkpoints in a temporary folder. `--summarise
FILE [FILE ...]` recomputes the selections and the summary of written results from their rows,
their targets merged into one result (runs over several groups of rigs, each its own command).
`--interpolate ALPHA ...` scores, after the last epoch, the pretrained and the adapted weights
averaged with each ALPHA (robust fine-tuning's weight averaging; `interpolated`, `select_alpha`,
`summary.interpolated`): does a mix keep the adaptation's one-view gain and lose less with the
test-time views, and can the held-out views choose the mix?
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


def run_target(pose_cfg, cfg, variant: str, work: Path, name: str, tta_views: int = 1,
               interpolate: tuple = ()) -> dict:
    from pipeline.adapt.loop import adapt, interpolated_state, pseudo_labels
    from pipeline.adapt.stage import _detector, _open, adapt_data, test_samples
    from pipeline.adapt.validation import heldout_error, hold_out_views
    from pipeline.pose.predict import predict_many_views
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
    errors = lambda joints, h=held: {f"{c:g}": heldout_error(joints, h, c) for c in CAPS}   # noqa: E731
    # --tta-views: the held-out persons predicted as the evaluation predicts (from the views the
    # adaptation kept, each in tta_views poses of the cube), indexed 0.. among themselves
    held_samples = [train[h.index] for h in held]
    held_tta = [replace(h, index=j) for j, h in enumerate(held)]
    rows = []
    caches = {"test": {}, "held": {}}   # each batch's encoded inputs, kept from one epoch to the next

    def measure(est, bank) -> dict:
        est.eval()
        row = {}
        avg, one = predict_many_views({"m": est}, test, tta_views=tta_views, encodings=caches["test"])
        row["test_mpjpe"] = _mpjpe(one["m"][0], gt)            # one view, bit for bit predict_many's
        row["heldout"] = errors(bank["joints"] if bank is not None else pseudo_labels(est, train)[0])
        if tta_views > 1:
            row["test_mpjpe_tta"] = _mpjpe(avg["m"][0], gt)
            held_avg = predict_many_views({"m": est}, held_samples, tta_views=tta_views, encodings=caches["held"])[0]
            row["heldout_tta"] = errors(held_avg["m"][0], held_tta)
        return row

    def score(epoch, est, bank):
        rows.append({"epoch": epoch + 1, **measure(est, bank)})
        return {}

    start = load_estimator(pretrained)
    score(-1, start, None)
    last, _ = adapt(samples, pretrained, work / f"{name}_{variant}.pt", acfg, on_epoch_end=score)
    target = {"persons": len(samples), "held_out": len(held), "test_persons": len(test), "counts": counts,
              "tta_views": tta_views, "rows": rows}
    if interpolate:
        # the pretrained and the last epoch's weights averaged (as robust fine-tuning does),
        # scored as the epochs are; the held-out errors are the label-free score of each alpha
        ends = [{k: v.detach().clone() for k, v in e.state_dict().items()} for e in (start, last)]
        target["interpolated"] = []
        for alpha in interpolate:
            est = load_estimator(pretrained)
            est.load_state_dict(interpolated_state(*ends, alpha))
            target["interpolated"].append({"alpha": alpha, **measure(est, None)})
    selections(target)
    m, kept = [r["test_mpjpe"] for r in rows], target["select"][f"{acfg.heldout_cap:g}"]["epoch"]
    print(f"heldout_views: {name}: {len(held)} of {len(samples)} persons with a view held out; test MPJPE "
          f"per epoch {m}; at cap {acfg.heldout_cap:g} keeps epoch {kept}", flush=True)
    if tta_views > 1:
        mt = [r["test_mpjpe_tta"] for r in rows]
        kt = target["select_tta"][f"{acfg.heldout_cap:g}"]
        print(f"heldout_views: {name}: with {tta_views} test-time views: test MPJPE per epoch {mt}; at cap "
              f"{acfg.heldout_cap:g} the one-view score keeps epoch {kt['one_view_score']['epoch']}, the "
              f"{tta_views}-view score epoch {kt['tta_score']['epoch']}", flush=True)
    return target


def _keep(errors: list) -> int:
    """The epoch adapt() keeps: the lowest held-out error, ties to the earliest; without any
    held-out view the pretrained weights (0)."""
    return 0 if errors[0] is None else int(np.argmin(errors))


def selections(target: dict) -> None:
    """Per cap, the epoch (0 = the pretrained weights) the selection keeps and its test MPJPE, as
    adapt() chooses. Beside them the last epoch's MPJPE and the better of the two. With test-time
    views (rows holding test_mpjpe_tta and heldout_tta) also `select_tta`: per cap, against the
    test MPJPE with those views, the epoch kept by the one-view held-out score (adapt()'s) and by
    the held-out score with the same test-time views, and `*_tta` beside the last/better figures."""
    rows = target["rows"]
    m = [r["test_mpjpe"] for r in rows]
    target["select"] = {}
    for c in CAPS:
        k = _keep([r["heldout"][f"{c:g}"] for r in rows])
        target["select"][f"{c:g}"] = {"epoch": k, "test_mpjpe": m[k]}
    target["last_mpjpe"], target["best_of_pretrained_and_last"] = m[-1], min(m[0], m[-1])
    if target.get("interpolated"):
        mix_selections(target)
    if not all("test_mpjpe_tta" in r and "heldout_tta" in r for r in rows):
        return
    mt = [r["test_mpjpe_tta"] for r in rows]
    target["select_tta"] = {}
    for c in CAPS:
        k1 = target["select"][f"{c:g}"]["epoch"]     # adapt()'s choice, made above
        kt = _keep([r["heldout_tta"][f"{c:g}"] for r in rows])
        target["select_tta"][f"{c:g}"] = {"one_view_score": {"epoch": k1, "test_mpjpe_tta": mt[k1]},
                                          "tta_score": {"epoch": kt, "test_mpjpe_tta": mt[kt]}}
    target["last_mpjpe_tta"], target["best_of_pretrained_and_last_tta"] = mt[-1], min(mt[0], mt[-1])


def mix_selections(target: dict) -> None:
    """With `interpolated` rows, per cap: `select_alpha`, the alpha the one-view held-out score
    keeps among the mixes alone (ties to the smallest), and `select_with_mixes`, what adapt()
    keeps with pose.adapt.mix_alphas (the alphas strictly between 0 and 1 here): the epochs'
    choice (`select`), replaced by a mix of the pretrained and the last epoch's weights where one
    has a strictly lower held-out error (ties to the smaller alpha); its epoch as in `select`
    (0 = the pretrained weights), alpha 1 = that epoch's weights, with its test MPJPE (and with
    the test-time views where the rows hold them)."""
    rows, inter = target["rows"], target["interpolated"]
    target["select_alpha"] = {f"{c:g}": inter[_keep([r["heldout"][f"{c:g}"] for r in inter])]["alpha"]
                              for c in CAPS}
    figures = [k for k in ("test_mpjpe", "test_mpjpe_tta") if all(k in r for r in rows + inter)]
    target["select_with_mixes"] = {}
    for c in CAPS:
        cap = f"{c:g}"
        k = target["select"][cap]["epoch"]
        best, kept = rows[k]["heldout"][cap], {"epoch": k, "alpha": 1.0, **{f: rows[k][f] for f in figures}}
        for r in inter:
            e = r["heldout"][cap]
            if 0 < r["alpha"] < 1 and e is not None and best is not None and e < best:
                best, kept = e, {"epoch": len(rows) - 1, "alpha": r["alpha"], **{f: r[f] for f in figures}}
        target["select_with_mixes"][cap] = kept


def _excess(figures, best) -> dict:
    """The figures' summed excess over `best` (mm, per target) and how many are at or below it."""
    return {"excess_mm": round(float(np.sum(np.subtract(figures, best))), 2),
            "at_or_below_best": int(np.sum(np.less_equal(figures, best)))}


def summary(targets: dict) -> dict:
    """Per cap, over the targets: how often the selection kept the better of the pretrained and
    the last epoch's weights, and the sum of its MPJPE above that better one (mm). With test-time
    views on every target also `tta`: the same against the test MPJPE with those views, for the
    one-view held-out score and for the score with the test-time views."""
    def excess(keep, best):
        return {"targets": len(keep), **_excess(keep, best)}

    def last_excess(suffix=""):
        return round(float(sum(t["last_mpjpe" + suffix] - t["best_of_pretrained_and_last" + suffix]
                               for t in targets.values())), 2)

    out = {}
    best = [t["best_of_pretrained_and_last"] for t in targets.values()]
    for c in CAPS:
        out[f"{c:g}"] = excess([t["select"][f"{c:g}"]["test_mpjpe"] for t in targets.values()], best)
    out["last_epoch_excess_mm"] = last_excess()
    if targets and all("select_tta" in t for t in targets.values()):
        best = [t["best_of_pretrained_and_last_tta"] for t in targets.values()]
        out["tta"] = {f"{c:g}": {score: excess([t["select_tta"][f"{c:g}"][score]["test_mpjpe_tta"]
                                                for t in targets.values()], best)
                                 for score in ("one_view_score", "tta_score")} for c in CAPS}
        out["tta"]["last_epoch_excess_mm"] = last_excess("_tta")
    if targets and all(t.get("interpolated") for t in targets.values()):
        out["interpolated"] = interpolation_summary(targets)
    return out


def interpolation_summary(targets: dict) -> dict:
    """Over the targets, against the better of the pretrained and the last epoch's weights (with
    the test-time views where the rows hold them): each alpha's summed excess (mm; negative: below
    that better one), the alpha chosen per target by the one-view held-out score at each cap, the
    choice among the epochs and the mixes (adapt()'s with pose.adapt.mix_alphas), and the best
    alpha per target (with labels: the bound)."""
    tta = all("test_mpjpe_tta" in r for t in targets.values() for r in t["interpolated"])
    key, best_key = ("test_mpjpe_tta", "best_of_pretrained_and_last_tta") if tta else \
        ("test_mpjpe", "best_of_pretrained_and_last")

    def excess(figures):
        return _excess(figures, [t[best_key] for t in targets.values()])

    def at(t, alpha):
        return next(r[key] for r in t["interpolated"] if r["alpha"] == alpha)

    alphas = [r["alpha"] for r in next(iter(targets.values()))["interpolated"]]
    out = {"scored": key, "targets": len(targets),
           "alpha": {f"{a:g}": excess([at(t, a) for t in targets.values()]) for a in alphas},
           "selected_by_heldout": {f"{c:g}": excess([at(t, t["select_alpha"][f"{c:g}"]) for t in targets.values()])
                                   for c in CAPS},
           # what adapt() keeps with pose.adapt.mix_alphas: the epochs' choice or a better mix
           "selected_with_epochs": {f"{c:g}": excess([t["select_with_mixes"][f"{c:g}"][key] for t in targets.values()])
                                    for c in CAPS},
           "best_alpha_per_target": excess([min(r[key] for r in t["interpolated"]) for t in targets.values()])}
    return out


def run(params: str, rigs: list[str], variant: str = "fused", tta_views: int = 1, interpolate: tuple = ()) -> dict:
    from pipeline.adapt.stage import load_configs
    from pipeline.analysis.views import simulated_sequence
    from pipeline.threads import torch_threads

    pose_cfg, cfg = load_configs(params)
    targets = {}
    with tempfile.TemporaryDirectory(prefix="heldout_views_") as tmp, torch_threads(pose_cfg.torch_threads):
        work = Path(tmp)
        if not rigs:
            targets["params"] = run_target(pose_cfg, cfg, variant, work, "params", tta_views, interpolate)
        for rig in rigs:
            adapt_paths = [str(simulated_sequence(rig, work / rig / f"adapt_{s}", s, FRAMES)) for s in ADAPT_SEEDS]
            test_path = str(simulated_sequence(rig, work / rig / "test", TEST_SEED, FRAMES))
            targets[rig] = run_target(pose_cfg, replace(cfg, target_data=adapt_paths, test_data=test_path),
                                      variant, work, rig, tta_views, interpolate)
    return {"variant": variant, "tta_views": tta_views, "heldout_fraction": cfg.heldout_fraction, "default_cap": cfg.heldout_cap,
            "interpolate": list(interpolate), "targets": targets, "summary": summary(targets)}


# what every merged file must agree on: the runs were made alike
SETTINGS = ("variant", "tta_views", "heldout_fraction", "default_cap", "interpolate")


def merged_results(paths: list[str]) -> dict:
    """The results written to `paths`, their targets merged (a target in two files, or files made
    with other settings, refused), the selections and the summary recomputed from the rows."""
    result, first = None, None
    for path in paths:
        try:
            part = json.loads(Path(path).read_text())
            for t in part["targets"].values():
                selections(t)
            settings = {k: part.get(k, {"tta_views": 1, "interpolate": []}.get(k)) for k in SETTINGS}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
            raise UserError(f"--summarise {path}: not a result of this command ({e})") from None
        if result is None:
            result, first = {**part, "targets": dict(part["targets"])}, settings
            continue
        other = {k: v for k, v in settings.items() if first[k] != v}
        if other:
            raise UserError(f"--summarise {path}: made with other settings than {paths[0]} ({other})")
        twice = sorted(set(part["targets"]) & set(result["targets"]))
        if twice:
            raise UserError(f"--summarise {path}: target(s) {twice} already in an earlier file")
        result["targets"].update(part["targets"])
    result["summary"] = summary(result["targets"])
    return result


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.heldout_views", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--rig", action="append", default=[], metavar="NAME",
                    help="a conf/rig option to simulate the target splits of (repeatable)")
    ap.add_argument("--variant", default="fused", choices=["fused", "camera_only"])
    ap.add_argument("--tta-views", type=int, default=1, metavar="N",
                    help="also score every epoch with N test-time views (pose.tta_views; the study evaluates "
                         "with 8): the test MPJPE and the held-out error of the held-out persons so predicted")
    ap.add_argument("--interpolate", type=float, nargs="+", default=[], metavar="ALPHA",
                    help="also score the pretrained and the last epoch's weights averaged, (1 - ALPHA) x "
                         "pretrained + ALPHA x adapted, for each ALPHA in [0, 1] (e.g. 0 0.25 0.5 0.75 1)")
    ap.add_argument("--out", default="metrics/heldout_views.json")
    ap.add_argument("--summarise", metavar="FILE", nargs="+", default=None,
                    help="recompute the selections and the summary of written results (their rows, the "
                         "measurements, unchanged; the targets of several files merged) into --out, adapting nothing")
    a = ap.parse_args(argv)
    if a.summarise:
        result = merged_results(a.summarise)
    else:
        if a.tta_views < 1:
            raise UserError(f"--tta-views: must be >= 1, got {a.tta_views}")
        bad = [x for x in a.interpolate if not 0 <= x <= 1]
        if bad:
            raise UserError(f"--interpolate: every ALPHA must be in [0, 1], got {bad}")
        result = run(a.params, a.rig, a.variant, a.tta_views, tuple(sorted(set(a.interpolate))))
    write_json_atomic(a.out, result)
    print(json.dumps(result["summary"]))


if __name__ == "__main__":
    main()
