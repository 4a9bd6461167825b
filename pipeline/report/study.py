"""The `report` stage: the study's tables and figures, with the paper's numbers beside ours.

    python -m pipeline.report --params params.yaml --out reports

writes reports/study.md (figures linked as reports/figures/*.png) and reports/study.html (the same
content, figures embedded: one self-contained file). It reads only what the repository's commands
write (metrics/*.json, metrics/*.csv, the simulated test splits, the fused checkpoint), at the
paths params.yaml gives the stages; an absent input gives a one-line note naming the command that
writes it, in place of its table or figure. A file that exists but is not what its command writes
(corrupt JSON, a missing key or column) stops the report with one line naming the file (exit 2).
The same inputs give a byte-identical study.md and study.html (see pipeline/report/figures.py).
What it shows, and how to read it: docs/report.md.
"""
from __future__ import annotations

import argparse
import hashlib
import math
from pathlib import Path

import numpy as np

from pipeline.report import paper
from pipeline.report.document import Document, Figure, Heading, Note, Para, Table, to_html, to_markdown
from pipeline.report.inputs import Inputs, get, number, read_csv, read_json, resolve_inputs, section
from sim.atomic import atomic_path, write_text_atomic
from sim.errors import UserError, cli_entry
from sim.typed_config import read_params

# the command that writes each input, for the notes in place of what is absent
RUN = {
    "detect": "dvc repro detect_eval",
    "pose": "dvc repro evaluate",
    "pose_panoptic": "dvc repro evaluate_panoptic",
    "adapt": "dvc repro evaluate_target",
    "adapt_ablation": "the loss ablation: docs/adapt.md, pose.adapt.terms",
    "random_rigs": "dvc repro experiments/random_rigs/dvc.yaml",
}
POSE_METHODS = ("fused", "camera_only", "lidar_only", "dlt")
FIGURES = ("detect_pr", "per_joint", "entropy_scatter", "entropy_lambda", "adapt_epochs", "layout_source",
           "layout_target", "overlay_sim", "overlay_real")


def mm(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.1f}"


def pair(a, b) -> str:
    return "-" if mm(a) == "-" else f"{mm(a)} / {mm(b)}"


def quoted(*values) -> str:
    """The paper's numbers as published (two decimals)."""
    return " / ".join(f"{v:.2f}" for v in values)


def not_run(path, command: str) -> str:
    return f"not run: {path} is absent ({command})"


def pose_row(doc, path, method):
    """(mpjpe, pa_mpjpe, count) of one method of a pose.json-layout file; None when the file or
    the method is absent (a study may train fewer variants)."""
    if doc is None or method not in doc:
        return None
    return (get(doc, path, f"{method}.mpjpe"), get(doc, path, f"{method}.pa_mpjpe"),
            doc[method].get("count") if isinstance(doc[method], dict) else None)


def _per_joint(rows, path) -> dict:
    out: dict = {}
    for k, r in enumerate(rows):
        out.setdefault(r["method"], {})[r["joint"]] = number(r["mpjpe"], f"{path}: row {k + 2} mpjpe")
    return out


def tested_on(doc, fallback: str) -> str:
    """The rig a metrics file's figures were measured on: its config.test_rig (the evaluation
    stages record it), else `fallback`, the rig its test split holds now."""
    cfg = doc.get("config") if isinstance(doc, dict) else None
    rig = cfg.get("test_rig") if isinstance(cfg, dict) else None
    return str(rig) if rig else fallback


# --- sections ----------------------------------------------------------------------------------
def scale_para(inp: Inputs, pose, pose_path, adapt, adapt_path) -> Para:
    bits = []
    if pose is not None and isinstance(pose.get("config"), dict):
        c = pose["config"]
        bits.append(f"pose networks: model {c.get('model')}, {c.get('grid')}^3 grid, {c.get('epochs')} epochs, "
                    f"{c.get('test_persons')} test persons on the {inp.source_rig} rig ({pose_path})")
    if adapt is not None and isinstance(adapt.get("config"), dict):
        c = adapt["config"]
        bits.append(f"adaptation: {c.get('epochs')} epochs, loss terms {', '.join(map(str, c.get('terms') or []))}, {c.get('test_persons')} "
                    f"target test persons ({adapt_path})")
    scale = "; ".join(bits) if bits else "no pose or adaptation metrics yet"
    return Para("Ours are small CPU runs on simulated data (2 cores, minutes per stage): " + scale +
                ". The paper's numbers (" + paper.CITATION + ") are on real captures and BasketBallSync, at a "
                "64^3 grid, trained on a GPU; they are quoted beside ours for orientation, not as a like-for-like "
                "comparison. Errors in mm (MPJPE / PA-MPJPE), AP in percent.")


def supervised_section(d: Document, inp: Inputs, pose, pan):
    d.add(Heading("Supervised, in-rig (paper " + paper.TABLE1 + ", supervised rows and DLT)"))
    if pose is None and pan is None:
        d.add(Note(not_run(inp.pose, RUN["pose"]) + "; " + not_run(inp.pose_panoptic, RUN["pose_panoptic"])))
        return
    rows, src, tgt = [], tested_on(pose, inp.source_rig), tested_on(pan, inp.target_rig)
    for m in POSE_METHODS:
        name, training, ref = paper.POSE[m]
        bb, pp = pose_row(pose, inp.pose, m), pose_row(pan, inp.pose_panoptic, m)
        rows.append([f"ours: {m}", training,
                     pair(*bb[:2]) if bb else "-", str(bb[2]) if bb and bb[2] is not None else "-",
                     pair(*pp[:2]) if pp else "-", str(pp[2]) if pp and pp[2] is not None else "-"])
        rows.append([f"paper: {name}", training, quoted(*ref["basketball"]), "", quoted(*ref["panoptic"]), ""])
    d.add(Table(["method", "training", f"{src} rig (paper: BasketBallSync)", "persons",
                 f"{tgt} rig (paper: Panoptic)", "persons"], rows,
                caption=f"ours: {inp.pose} ({src}), {inp.pose_panoptic} ({tgt}), each trained and "
                        f"tested on its own simulated rig; paper: {paper.TABLE1}, {paper.CITATION}. The paper's RGB-only supervised "
                        "row is VoxelPose; ours is our network without its LiDAR branch."))
    for doc, path, cmd in ((pose, inp.pose, RUN["pose"]), (pan, inp.pose_panoptic, RUN["pose_panoptic"])):
        if doc is None:
            d.add(Note(not_run(path, cmd)))
    rigs, read = {}, []
    for title, path in ((f"{src} rig", inp.pose_per_joint), (f"{tgt} rig", inp.pose_panoptic_per_joint)):
        rows_csv = read_csv(path, ("method", "joint", "mpjpe"))
        if rows_csv:
            rigs[title] = _per_joint(rows_csv, path)
            read.append(str(path))
    if rigs:
        from pipeline.report.figures import per_joint_bars

        d.add(Figure("per_joint", per_joint_bars(rigs),
                     "per-joint MPJPE of each method, in-rig (" + ", ".join(read) + ")"))
    else:
        d.add(Note(not_run(inp.pose_per_joint, RUN["pose"]) + ": no per-joint figure"))


def _adapt_variants(adapt, path) -> dict:
    if "variants" in adapt:
        return section(adapt, path, "variants")
    variant = adapt.get("config", {}).get("variant", "fused") if isinstance(adapt.get("config"), dict) else "fused"
    return {variant: section(adapt, path, "target")}


def adapted_section(d: Document, inp: Inputs, adapt):
    d.add(Heading("Unsupervised adaptation to the target rig (paper " + paper.TABLE1 + ", unsupervised rows)"))
    if adapt is None:
        d.add(Note(not_run(inp.adapt, RUN["adapt"])))
        return
    variants = _adapt_variants(adapt, inp.adapt)
    # the second figure (evaluate_target since session 10): the same persons on ground-truth-box crops
    with_gt = "gt_boxes" in adapt

    def gt_pair(v, m):   # evaluate_target writes it for the first variant by default (pose.adapt.gt_boxes)
        if not with_gt:
            return []
        if m not in section(adapt, inp.adapt, "gt_boxes.variants").get(v, {}):
            return ["-"]
        return [pair(get(adapt, inp.adapt, f"gt_boxes.variants.{v}.{m}.mpjpe"),
                     get(adapt, inp.adapt, f"gt_boxes.variants.{v}.{m}.pa_mpjpe"))]

    rows = []
    first = next(iter(variants), None)
    if first is not None and "dlt" in variants[first]:
        p = paper.POSE["dlt"][2]["panoptic"]
        rows.append(["DLT triangulation", "-", "unsupervised",
                     pair(get(adapt, inp.adapt, f"variants.{first}.dlt.mpjpe") if "variants" in adapt else
                          get(adapt, inp.adapt, "target.dlt.mpjpe"),
                          get(adapt, inp.adapt, f"variants.{first}.dlt.pa_mpjpe") if "variants" in adapt else
                          get(adapt, inp.adapt, "target.dlt.pa_mpjpe")),
                     *gt_pair(first, "dlt"), "-", f"{quoted(*p)} (paper {paper.TABLE1})"])
    refs = {("fused", "adapted"): (paper.ADAPTED["fused"][1]["panoptic"], "paper " + paper.TABLE1),
            ("camera_only", "adapted"): (paper.ADAPTED["camera_only"][1]["panoptic"], "paper " + paper.TABLE1),
            ("fused", "direct"): ((paper.SCENE["basketball"][1],), "paper, " + paper.SCENE_SOURCE + ", BasketBall rig"),
            ("fused", "oracle"): (paper.POSE["fused"][2]["panoptic"], "paper " + paper.TABLE1 + ", supervised"),
            ("camera_only", "oracle"): (paper.POSE["camera_only"][2]["panoptic"],
                                        "paper " + paper.TABLE1 + ", VoxelPose supervised")}
    training = {"direct": f"none on the target (pretrained on the {inp.source_rig} rig)",
                "adapted": f"unsupervised (pretrained on the {inp.source_rig} rig)",
                "oracle": "supervised with the target's labels"}
    key = (lambda v, m: f"variants.{v}.{m}") if "variants" in adapt else (lambda v, m: f"target.{m}")
    for v, rowsv in variants.items():
        if not isinstance(rowsv, dict):
            raise UserError(f"{inp.adapt}: variants.{v}: expected a mapping, got {type(rowsv).__name__}")
        for m in ("direct", "adapted", "oracle"):
            if m not in rowsv:
                continue
            ref = refs.get((v, m))
            h = rowsv[m].get("mean_max_entropy") if isinstance(rowsv[m], dict) else None
            rows.append([v, m, training[m], pair(get(adapt, inp.adapt, key(v, m) + ".mpjpe"),
                                                 get(adapt, inp.adapt, key(v, m) + ".pa_mpjpe")),
                         *gt_pair(v, m), "-" if h is None else f"{number(h, f'{inp.adapt}: {key(v, m)}.mean_max_entropy'):.2f}",
                         "-" if ref is None else f"{quoted(*ref[0])} ({ref[1]})"])
    cfg = adapt.get("config") if isinstance(adapt.get("config"), dict) else {}
    tgt = tested_on(adapt, inp.target_rig)
    d.add(Table(["variant", "model", "training", f"ours: {tgt} target rig (detector crops)",
                 *(["ours: ground-truth-box crops"] if with_gt else []), "mean max entropy (nats)",
                 "paper: Panoptic"], rows,
                caption=f"ours: {inp.adapt}, {cfg.get('test_persons', '?')} persons of the target test split, "
                        "the same persons and inputs for every row"
                        + (" (ground-truth-box crops: the same persons and 2D detections, cubes cropped by their "
                           "labelled boxes)" if with_gt else "")
                        + "; paper: pretrained on BasketBall, adapted to Panoptic"
                        + (" (the same direction as ours)." if (inp.source_rig, tgt) == ("basketball", "panoptic")
                           else f"; ours: {inp.source_rig} -> {tgt}.")))
    fused = variants.get("fused")
    if isinstance(fused, dict) and all(m in fused for m in ("adapted", "direct", "dlt")):
        a = get(adapt, inp.adapt, key("fused", "adapted") + ".mpjpe")
        def ratio(other):   # "-" where a figure is not defined (DLT on a one-camera rig)
            r = a / get(adapt, inp.adapt, key("fused", other) + ".mpjpe")
            return f"{r:.2f}" if math.isfinite(r) else "-"

        ratios = [f"adapted / DLT {ratio('dlt')} (target <= 0.6)", f"adapted / direct {ratio('direct')} (target <= 0.5)"]
        if "oracle" in fused:
            ratios.append(f"adapted / oracle {ratio('oracle')} (aim <= 1.3)")
        d.add(Para("Fused model on the target rig, MPJPE ratios (issue 10's targets): " + "; ".join(ratios) + "."))
    sel, alphas = cfg.get("selected_epoch"), cfg.get("selected_alpha")
    if isinstance(sel, dict) and sel:
        from pipeline.adapt.loop import kept_weights   # the adapt loop says the same

        def kept(v, k):
            a = alphas.get(v, 1.0) if isinstance(alphas, dict) else 1.0
            return "-" if not isinstance(k, int) or not isinstance(a, (int, float)) else kept_weights(k, a)
        d.add(Para("Adapted weights kept (label-free, by the views held out of the adaptation, pose.adapt.select = "
                   f"{cfg.get('select', '?')}; docs/adapt.md, \"Held-out views\"), of "
                   f"{cfg.get('epochs', '?')} epochs: " + "; ".join(f"{v}: {kept(v, k)}" for v, k in sel.items()) + "."))
    vpj = cfg.get("views_per_joint")
    if isinstance(vpj, (int, float)) and not isinstance(vpj, bool):
        from pipeline.adapt.loop import FEW_VIEWS_EVIDENCE   # the adapt loop's warning says the same
        d.add(Para(f"On the {tgt} target a detected joint of the test persons is seen in {vpj:.1f} views on "
                   f"average (label-free: their links to the 2D detections). {FEW_VIEWS_EVIDENCE[0].upper()}"
                   f"{FEW_VIEWS_EVIDENCE[1:]} (docs/adapt.md, \"How many views\"; `python -m "
                   "pipeline.analysis.views` counts it for a rig before adapting)."))


def detection_section(d: Document, inp: Inputs, det):
    d.add(Heading("Person detection (paper: " + paper.DETECTION_SOURCE + ")"))
    if det is None:
        d.add(Note(not_run(inp.detect, RUN["detect"])))
    else:
        rows = []
        frames = det.get("num_frames", "?")
        for method, rep in det.items():
            if not isinstance(rep, dict):
                continue
            vals = [mm(get(det, inp.detect, f"{method}.{k}")) for k in ("AP50_3d", "AP70_3d", "AP50_bev", "AP70_bev")]
            extra = [mm(get(det, inp.detect, f"{method}.{k}", allow_none=True)) if k in rep else "-"
                     for k in ("MOTA", "IDF1")]
            rows.append([f"ours ({frames} simulated {inp.source_rig} test frames)", label_det(method), *vals, *extra])
        for data, method, ap50, ap70 in paper.DETECTION:
            rows.append([f"paper, real {data}", method, quoted(ap50), quoted(ap70), "", "", "", ""])
        d.add(Table(["source", "method", "AP50 3D", "AP70 3D", "AP50 BEV", "AP70 BEV", "MOTA", "IDF1"], rows,
                    caption=f"ours: {inp.detect} (trained on simulated data only: the paper's comparable row is "
                            "'pretrained on synthetic only'); paper: " + paper.DETECTION_SOURCE + ", " + paper.CITATION + "."))
    pr = read_csv(inp.detect_pr, ("method", "iou", "mode", "recall", "precision"))
    if pr:
        from pipeline.report.figures import pr_curves

        curves: dict = {}
        for k, r in enumerate(pr):
            c = curves.setdefault((r["method"], r["iou"], r["mode"]), ([], []))
            c[0].append(number(r["recall"], f"{inp.detect_pr}: row {k + 2} recall"))
            c[1].append(number(r["precision"], f"{inp.detect_pr}: row {k + 2} precision"))
        d.add(Figure("detect_pr", pr_curves(curves),
                     f"precision-recall curves of the detectors ({inp.detect_pr}); solid: 3D IoU, dashed: bird's-eye"))
    else:
        d.add(Note(not_run(inp.detect_pr, RUN["detect"]) + ": no precision-recall figure"))


def label_det(method: str) -> str:
    return {"pointpillars": "PointPillars", "cluster": "clustering baseline"}.get(method, method)


def _rank(values: dict) -> list:
    return sorted(values, key=lambda k: values[k])


def ablation_section(d: Document, inp: Inputs, abl):
    d.add(Heading("Loss ablation of the adaptation (paper: " + paper.ABLATION_SOURCE + ")"))
    if abl is None:
        d.add(Note(not_run(inp.adapt_ablation, RUN["adapt_ablation"])))
        return
    rows, ours, ours_pa = [], {}, {}
    for k, (name, ref) in paper.ABLATION.items():
        if k in abl:
            ours[k] = get(abl, inp.adapt_ablation, f"{k}.mpjpe")
            ours_pa[k] = get(abl, inp.adapt_ablation, f"{k}.pa_mpjpe")
            cell = pair(ours[k], get(abl, inp.adapt_ablation, f"{k}.pa_mpjpe"))
        else:
            cell = "-"
        rows.append([name, cell, quoted(ref)])
    d.add(Table(["loss terms", f"ours: {tested_on(abl, inp.target_rig)} target rig (MPJPE / PA-MPJPE)", "paper: BasketBallSync (MPJPE)"],
                rows, caption=f"ours: {inp.adapt_ablation}; paper: {paper.ABLATION_SOURCE}, {paper.CITATION}."))
    if len(ours) >= 2:
        theirs = {k: paper.ABLATION[k][1] for k in ours}
        mine, ref = _rank(ours), _rank(theirs)
        names = lambda order: " < ".join(paper.ABLATION[k][0] for k in order)  # noqa: E731
        # the spread says whether an ordering means anything at this test size
        spread = f"ours span {max(ours.values()) - min(ours.values()):.1f} mm MPJPE, best to worst"
        if mine == ref:
            d.add(Para(f"Ordering (best first) matches the paper's: {names(mine)} ({spread})."))
        else:
            d.add(Para(f"Ordering (best first) differs from the paper's: ours {names(mine)}; paper {names(ref)} "
                       f"({spread}; see docs/adapt.md for why)."))
        d.add(Para(f"By PA-MPJPE, ours: {names(_rank(ours_pa))}."))
    # each row's own label-free selection (pose.adapt.select, mix_alphas): the rows may differ in
    # the weights kept as well as in the terms
    kept = {k: abl[k] for k in ours if isinstance(abl.get(k), dict) and isinstance(abl[k].get("selected_epoch"), int)}
    if kept:
        from pipeline.adapt.loop import kept_weights

        d.add(Para("Weights each row kept (by the held-out views, as the stage): " + "; ".join(
            f"{paper.ABLATION[k][0]}: {kept_weights(r['selected_epoch'], r.get('selected_alpha', 1.0))}"
            for k, r in kept.items()) + "."))


def scene_section(d: Document, inp: Inputs, pan, adapt, rr_pan, rr_bb, pose):
    d.add(Heading("Scene setup: pretraining rig vs test rig, no adaptation (paper: " + paper.SCENE_SOURCE + ")"))
    rows = []
    if pan is not None and "fused" in pan:
        r = pose_row(pan, inp.pose_panoptic, "fused")
        rig = tested_on(pan, inp.target_rig)
        rows.append([f"matched: simulated {rig} rig", rig, "fused", pair(*r[:2]), str(r[2] or "-"),
                     quoted(paper.SCENE["matched"][1]), str(inp.pose_panoptic)])
    if adapt is not None:
        variants = _adapt_variants(adapt, inp.adapt)
        key = (lambda v: f"variants.{v}.direct") if "variants" in adapt else (lambda v: "target.direct")
        cfg = adapt["config"] if isinstance(adapt.get("config"), dict) else {}
        for v, rv in variants.items():
            if isinstance(rv, dict) and "direct" in rv:
                rows.append([f"simulated {inp.source_rig} rig", tested_on(adapt, inp.target_rig), v,
                             pair(get(adapt, inp.adapt, key(v) + ".mpjpe"), get(adapt, inp.adapt, key(v) + ".pa_mpjpe")),
                             str(cfg.get("test_persons", "-")),
                             quoted(paper.SCENE["basketball"][1]) if v == "fused" else "-", str(inp.adapt)])
    for doc, path, test in ((rr_pan, inp.random_rigs_panoptic, inp.target_rig),
                            (rr_bb, inp.random_rigs_basketball, inp.source_rig)):
        if doc is None:
            continue
        for m in ("fused", "camera_only", "dlt"):
            r = pose_row(doc, path, m)
            if r:
                rows.append(["randomised simulated rigs" if m != "dlt" else "- (DLT, no training)", tested_on(doc, test), m,
                             pair(*r[:2]), str(r[2] or "-"), "-", str(path)])
    if pose is not None and "fused" in pose and rr_bb is not None:
        r = pose_row(pose, inp.pose, "fused")
        rig = tested_on(pose, inp.source_rig)
        rows.append([f"matched: simulated {rig} rig", rig, "fused", pair(*r[:2]), str(r[2] or "-"),
                     "-", str(inp.pose)])
    if rows:
        d.add(Table(["pretrained on", "tested on", "variant", "ours (MPJPE / PA-MPJPE)", "persons",
                     "paper: Panoptic (MPJPE)", "source"], rows,
                    caption="paper: pretrained on a simulated rig and tested on real Panoptic without adaptation "
                            f"({paper.SCENE_SOURCE}, {paper.CITATION}); ours: each row's source file, test persons as counted there."))
    else:
        d.add(Note(not_run(inp.pose_panoptic, RUN["pose_panoptic"]) + "; " + not_run(inp.adapt, RUN["adapt"])))
    if rr_pan is None and rr_bb is None:
        d.add(Note(f"not run: {inp.random_rigs_panoptic} and {inp.random_rigs_basketball} are absent "
                   f"({RUN['random_rigs']}): no randomised-rig rows"))


def _threshold(ent_doc, lam: float):
    for v in ent_doc.values() if ent_doc else ():
        if isinstance(v, dict):
            for m in ("direct", "adapted"):
                rows = v.get(m).get("by_lambda") if isinstance(v.get(m), dict) else None
                for r in rows if isinstance(rows, list) else ():
                    if (isinstance(r, dict) and isinstance(r.get("lambda"), (int, float))
                            and abs(float(r["lambda"]) - lam) < 1e-9 and isinstance(r.get("threshold_nats"), (int, float))):
                        return float(r["threshold_nats"])
    return None


def entropy_section(d: Document, inp: Inputs, ent, lam: float):
    d.add(Heading("Entropy as a label-free error signal (target rig)"))
    rho: dict = {}
    if ent is None:
        d.add(Note(not_run(inp.adapt_entropy, RUN["adapt"])))
    else:
        rows, series, epochs = [], {}, {}
        for v, rv in ent.items():
            if not isinstance(rv, dict):
                raise UserError(f"{inp.adapt_entropy}: {v}: expected a mapping, got {type(rv).__name__}")
            for m in ("direct", "adapted"):
                if m not in rv:
                    continue
                r = get(ent, inp.adapt_entropy, f"{v}.{m}.spearman_max_entropy_vs_mpjpe", allow_none=True)
                rho[(v, m)] = r
                by = section(ent, inp.adapt_entropy, f"{v}.{m}.by_lambda", list)
                lams, frac, err = [], [], []
                for k, row in enumerate(by):
                    where = f"{inp.adapt_entropy}: {v}.{m}.by_lambda[{k}]"
                    if not isinstance(row, dict):
                        raise UserError(f"{where}: expected a mapping")
                    lams.append(number(row.get("lambda"), f"{where}.lambda"))
                    frac.append(number(row.get("kept_fraction"), f"{where}.kept_fraction"))
                    err.append(number(row.get("kept_mpjpe"), f"{where}.kept_mpjpe", allow_none=True))
                series[(v, m)] = (lams, frac, err)
                at = [i for i, x in enumerate(lams) if abs(x - lam) < 1e-9]
                rows.append([v, m, "-" if r is None else f"{r:.2f}", str(rv[m].get("persons", "-")),
                             f"{frac[at[0]]:.2f}" if at else "-", mm(err[at[0]]) if at else "-"])
            if isinstance(rv.get("epochs"), list) and rv["epochs"]:
                s = {"epoch": [], "kept": [], "entropy": [], "mpjpe": []}
                for k, row in enumerate(rv["epochs"]):
                    where = f"{inp.adapt_entropy}: {v}.epochs[{k}]"
                    if not isinstance(row, dict):
                        raise UserError(f"{where}: expected a mapping")
                    s["epoch"].append(number(row.get("epoch"), f"{where}.epoch"))
                    persons = number(row.get("persons"), f"{where}.persons")
                    s["kept"].append(number(row.get("kept_pseudo_labels"), f"{where}.kept_pseudo_labels")
                                     / max(persons, 1.0))
                    s["entropy"].append(number(row.get("mean_max_entropy"), f"{where}.mean_max_entropy"))
                    s["mpjpe"].append(number(row.get("test_mpjpe"), f"{where}.test_mpjpe", allow_none=True))
                if all(x is None for x in s["mpjpe"]):
                    s["mpjpe"] = None
                epochs[v] = s
        d.add(Table(["variant", "model", "Spearman rho (max entropy vs MPJPE)", "persons",
                     f"kept at lambda {lam:g}", f"MPJPE of kept at lambda {lam:g}"], rows,
                    caption=f"{inp.adapt_entropy}: per person of the target test split, the maximum joint entropy "
                            "against the person's MPJPE; lambda is in nats at 64^3, scaled to the grid as the "
                            "L3D gate is."))
        from pipeline.report.figures import epoch_curves, lambda_curves

        if series:
            d.add(Figure("entropy_lambda", lambda_curves(series, lam),
                         f"fraction of target test persons below the entropy gate, and their MPJPE, against "
                         f"lambda ({inp.adapt_entropy}); dotted: the configured lambda {lam:g}"))
        if epochs:
            d.add(Figure("adapt_epochs", epoch_curves(epochs),
                         "per adaptation epoch: the fraction of unlabelled persons whose pseudo-label passed the "
                         "gate, their mean max entropy" + (", the target test MPJPE" if any(
                             s["mpjpe"] for s in epochs.values()) else "") + f" ({inp.adapt_entropy})"))
        else:
            d.add(Note(f"not drawn: {inp.adapt_entropy} has no per-epoch rows (adapt_log.json absent when "
                       "evaluate_target ran)"))
    persons = read_csv(inp.adapt_persons, ("variant", "model", "max_entropy", "mpjpe"))
    if not persons:
        d.add(Note(not_run(inp.adapt_persons, RUN["adapt"]) + ": no entropy-vs-error scatter"))
        return
    from scipy.stats import spearmanr

    from pipeline.report.figures import entropy_scatter

    pts: dict = {}
    for k, r in enumerate(persons):
        h = number(r["max_entropy"], f"{inp.adapt_persons}: row {k + 2} max_entropy")
        e = number(r["mpjpe"], f"{inp.adapt_persons}: row {k + 2} mpjpe")
        p = pts.setdefault(r["variant"], {}).setdefault(r["model"], ([], []))
        p[0].append(h)
        p[1].append(e)
    panels = {}
    for v, models in pts.items():
        panels[v] = {}
        for m, (h, e) in sorted(models.items(), key=lambda kv: ("direct", "adapted").index(kv[0])
                                if kv[0] in ("direct", "adapted") else 2):
            r = rho.get((v, m))
            if r is None and len(h) > 2:   # no entropy JSON: the same statistic, from the rows
                r = float(spearmanr(h, e).statistic)
            panels[v][m] = (np.array(h), np.array(e), r)
    d.add(Figure("entropy_scatter", entropy_scatter(panels, _threshold(ent, lam), lam),
                 f"per target test person: maximum joint entropy against MPJPE ({inp.adapt_persons}), before "
                 "(direct transfer) and after adaptation; dotted: the L3D gate"))


def scenes_section(d: Document, inp: Inputs, params: dict, overlays: bool):
    from pipeline.report import scenes

    d.add(Heading("Rigs and skeleton overlays"))
    for name, data_dir, title in (("layout_source", inp.test_data, f"{inp.source_rig} rig (source)"),
                                  ("layout_target", inp.target_test_data, f"{inp.target_rig} rig (target)")):
        out = scenes.rig_layout(data_dir, params, title)
        d.add(Note(out) if isinstance(out, str) else Figure(name, *out))
    if not overlays:
        d.add(Note("not drawn: skeleton overlays skipped (--no-overlays)"))
        return
    from pipeline.threads import torch_threads

    with torch_threads(2):
        sim = scenes.sim_overlay(inp.test_data, inp.pose_checkpoint, inp.detector_checkpoint, inp.crop_enlarge,
                                 inp.detector_match_m)
        d.add(Note(sim) if isinstance(sim, str) else Figure("overlay_sim", *sim))
        real = scenes.real_overlay(inp.licampose_examples, inp.pose_checkpoint)
        d.add(Note(real) if isinstance(real, str) else Figure("overlay_real", *real))


def inputs_table(inp: Inputs) -> Table:
    rows = []
    for name in ("detect", "detect_pr", "pose", "pose_per_joint", "pose_panoptic", "pose_panoptic_per_joint",
                 "adapt", "adapt_entropy", "adapt_persons", "adapt_ablation", "random_rigs_panoptic",
                 "random_rigs_basketball"):
        p = getattr(inp, name)
        if p is None:
            rows.append([name, "-", "not configured in params.yaml"])
        elif Path(p).is_file():
            rows.append([name, str(p), hashlib.sha256(Path(p).read_bytes()).hexdigest()[:12]])
        else:
            rows.append([name, str(p), "absent"])
    return Table(["input", "file", "sha256 (first 12) / status"], rows,
                 caption="the files this report was built from")


def build(inp: Inputs, overlays: bool = True) -> Document:
    params = read_params(inp.params)
    det = read_json(inp.detect)
    pose = read_json(inp.pose)
    pan = read_json(inp.pose_panoptic)
    adapt = read_json(inp.adapt)
    ent = read_json(inp.adapt_entropy)
    abl = read_json(inp.adapt_ablation)
    rr_pan = read_json(inp.random_rigs_panoptic)
    rr_bb = read_json(inp.random_rigs_basketball)
    d = Document("LiCamPose study report")
    d.add(scale_para(inp, pose, inp.pose, adapt, inp.adapt))
    supervised_section(d, inp, pose, pan)
    adapted_section(d, inp, adapt)
    detection_section(d, inp, det)
    ablation_section(d, inp, abl)
    scene_section(d, inp, pan, adapt, rr_pan, rr_bb, pose)
    entropy_section(d, inp, ent, inp.entropy_lambda)
    scenes_section(d, inp, params, overlays)
    d.add(Heading("Inputs"), inputs_table(inp))
    return d


def write(doc: Document, out_dir) -> list[Path]:
    """study.md, study.html and figures/<name>.png under out_dir, each written atomically; a figure
    of an earlier run that this run could not draw is removed, so no stale picture survives."""
    out = Path(out_dir)
    fig_dir = out / "figures"
    drawn = {f.name for f in doc.figures}
    for f in doc.figures:
        with atomic_path(fig_dir / f"{f.name}.png") as tmp:
            tmp.write_bytes(f.png)
    for name in FIGURES:
        stale = fig_dir / f"{name}.png"
        if name not in drawn and stale.is_file():
            stale.unlink()
    write_text_atomic(out / "study.md", to_markdown(doc))
    write_text_atomic(out / "study.html", to_html(doc))
    return [out / "study.md", out / "study.html"]


@cli_entry
def main(argv=None):
    from pipeline.cli import check_output_path

    ap = argparse.ArgumentParser(prog="python -m pipeline.report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", default="reports", help="folder for study.md, study.html and figures/")
    ap.add_argument("--detect-metrics", default="metrics/detect.json",
                    help="the detect_eval stage's --metrics (default: the study's)")
    ap.add_argument("--detect-pr", default="metrics/detect_pr.csv", help="the detect_eval stage's --pr")
    ap.add_argument("--licampose-examples", default="../shared/licampose_examples",
                    help="LiCamPose example data for the real-frame overlay (a note when absent)")
    ap.add_argument("--no-overlays", action="store_true", help="skip the skeleton overlays (no network runs)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file, expected a folder")
    for name in ("study.md", "study.html"):
        check_output_path(out / name, "--out")
    inp = resolve_inputs(args.params, args.detect_metrics, args.detect_pr, args.licampose_examples)
    doc = build(inp, overlays=not args.no_overlays)
    for p in write(doc, out):
        print(f"report: wrote {p}")
    notes = [b.text for b in doc.blocks if isinstance(b, Note)]
    print(f"report: {len(doc.figures)} figures, {len(notes)} notes for absent inputs")


if __name__ == "__main__":
    main()
