"""Stage entry points of the unsupervised adaptation to a target rig.

    python -m pipeline.adapt.stage adapt --params params.yaml
    python -m pipeline.adapt.stage evaluate --params params.yaml

Both read the `pose` section of params.yaml (the pretrained checkpoints <pose.out_dir>/<variant>.pt,
the cube, crop settings, the detector checkpoint) and its subsection `pose.adapt`
(AdaptStageConfig; every key optional, unknown keys are an error).

adapt: opens `target_data` WITHOUT labels (sim.dataset labels=False: no joints, boxes, point ids
or grouping of 2D detections by person are read), boxes from the detector (PointPillars at
pose.detector_checkpoint, else the clustering baseline), each box linked to each view's unordered
2D detections (pipeline.adapt.association), then adapts every variant in `variants` from its
pretrained checkpoint (pipeline.adapt.loop) into <out_dir>/<variant>.pt, resumable per epoch,
keeping the weights (an epoch's or the pretrained ones) that predict the views held out of the
adaptation best (pose.adapt.select; pipeline.adapt.validation).
The supervised oracle is not trained here: it is the in-rig run of the pose stage on the target
rig's labelled training split (`pose_runs.panoptic` of the default study, its checkpoints in
`oracle_dir`), so the adaptation study and the in-rig table share one model.

evaluate: on the labelled `test_data` (same rig), the persons the detector finds with their
associated 2D detections (each matched to a labelled person, for the error only, by the bird's-eye
distance between the skeleton triangulated from its linked detections and the person's joints, <=
pose.detector_match_m: a box straddling two persons is scored as the one its links show), so every
method sees the same persons and inputs: DLT triangulation, direct transfer (pretrained), adapted
and oracle; MPJPE and PA-MPJPE (mm) to `metrics` as
{"target": {"dlt", "direct", "adapted", "oracle"}, "variants": {...}, "gt_boxes": {"target", "variants"},
"config": ...}; the top-level entries are those of the first variant (the fused model by default);
`gt_boxes` is the second figure: the same persons, models and 2D detections on cubes cropped by
their ground-truth boxes instead of the detector's (gt_box_samples), for the variants `gt_boxes`
names (the first by default). Beside it,
<metrics stem>_entropy.json: per variant, for direct and adapted, the Spearman correlation of the
per-person maximum joint entropy with the per-person MPJPE and, per lambda, the fraction of persons
kept and their MPJPE; and per adaptation epoch the number of pseudo-labels that passed the gate and
the test MPJPE of that epoch's weights (<out_dir>/epochs/). The same as flat CSVs for DVC plots:
<stem>_persons.csv (per test person: max entropy, MPJPE), <stem>_lambda.csv, <stem>_epochs.csv.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.adapt.association import AssociationConfig
from pipeline.adapt.data import TargetDataConfig, detector_boxes, frame_samples, target_samples
from pipeline.adapt.loop import TERMS, AdaptConfig, views_per_joint
from pipeline.adapt.losses import AdaptLossConfig
from pipeline.metrics import triangulated_fraction
from sim.atomic import write_json_atomic, write_text_atomic
from sim.errors import UserError, cli_entry
from sim.typed_config import build_dataclass, path_list


GT_BOXES = ("first", "all", "none")


@dataclass
class AdaptStageConfig:
    # unlabelled adaptation split(s) of the target rig: one dataset directory or a list of them
    # (several short sequences: more bodies and motions than one long one)
    target_data: str | list = "data/sim/target_adapt"
    test_data: str = "data/sim/target_test"      # labelled test split of the same rig
    variants: list = field(default_factory=lambda: ["fused", "camera_only"])   # the 2D loss needs camera input: no lidar_only
    out_dir: str = "data/adapt"
    metrics: str = "metrics/adapt.json"
    epochs: int = 4
    batch_size: int = 8
    lr: float = 3e-4
    lr_schedule: str = "cosine"   # constant | cosine (per step over epochs, down to lr * lr_min_factor)
    lr_min_factor: float = 0.05
    seed: int = 0
    progress: bool = True
    terms: list = field(default_factory=lambda: list(TERMS))   # ablation: any non-empty subset of 2d, 3d, prior
    loss: AdaptLossConfig = field(default_factory=AdaptLossConfig)
    augment: bool = True       # random views in the training steps (AdaptConfig.augment)
    # label-free model selection by held-out views (AdaptConfig; docs/adapt.md, "Held-out views")
    heldout_fraction: float = 0.25
    heldout_cap: float = 0.05
    select: str = "heldout"    # heldout | last
    # with select heldout, also the pretrained and last epoch's weights averaged (AdaptConfig.mix_alphas)
    mix_alphas: list = field(default_factory=lambda: [0.25, 0.5, 0.75])
    association: AssociationConfig = field(default_factory=AssociationConfig)
    min_points: int = 1          # boxes with fewer LiDAR points are skipped (counted)
    max_persons: int = 400       # seeded subset of the adaptation persons (CPU budget)
    max_test_persons: int = 400
    oracle_dir: str = ""   # <oracle_dir>/<variant>.pt: supervised in-rig checkpoints ("" = no oracle row)
    # evaluate's second figure, the test persons on ground-truth-box crops: for the first variant
    # (the headline `target`), every variant, or none; each costs one more encoding of the crops in
    # the test-time views (measured in the default study: evaluate_target 50 s without, 78 s with
    # the fused figure, 87 s with both; docs/adapt.md)
    gt_boxes: str = "first"

    def __post_init__(self):
        self.validate()

    def validate(self):
        from pipeline.pose.nets import MODALITIES

        bad = [v for v in self.variants if v not in MODALITIES or v == "lidar_only"]
        if bad or not self.variants:
            raise ValueError(f"variants: a non-empty subset of ['fused', 'camera_only'] (the 2D loss needs "
                             f"camera evidence), got {self.variants}")
        self.target_paths()
        for k in ("test_data", "out_dir", "metrics"):
            if not isinstance(getattr(self, k), str) or not getattr(self, k):
                raise ValueError(f"{k}: must be a non-empty path, got {getattr(self, k)!r}")
        if not isinstance(self.oracle_dir, str):
            raise ValueError(f"oracle_dir: must be a path or '' (no oracle), got {self.oracle_dir!r}")
        if self.gt_boxes not in GT_BOXES:
            raise ValueError(f"gt_boxes: must be one of {list(GT_BOXES)}, got {self.gt_boxes!r}")
        if self.max_test_persons < 1:
            raise ValueError(f"max_test_persons: must be >= 1, got {self.max_test_persons}")
        self.adapt_config()
        self.data_config(0.2)

    def target_paths(self) -> list:
        return path_list(self.target_data, "target_data")

    def adapt_config(self) -> AdaptConfig:
        return AdaptConfig(epochs=self.epochs, batch_size=self.batch_size, lr=self.lr, seed=self.seed,
                           progress=self.progress, terms=list(self.terms), loss=self.loss,
                           augment=self.augment, lr_schedule=self.lr_schedule,
                           lr_min_factor=self.lr_min_factor, heldout_fraction=self.heldout_fraction,
                           heldout_cap=self.heldout_cap, select=self.select,
                           mix_alphas=list(self.mix_alphas))

    def data_config(self, crop_enlarge: float) -> TargetDataConfig:
        return TargetDataConfig(crop_enlarge=crop_enlarge, min_points=self.min_points,
                                max_persons=self.max_persons, association=self.association)

    @classmethod
    def from_dict(cls, d: dict | None, prefix: str = "pose.adapt") -> "AdaptStageConfig":
        """Build from the `pose.adapt` mapping with the project's typed loader (sim.typed_config):
        each problem is one ConfigError (a ValueError) naming the key under `prefix`."""
        return build_dataclass(cls, d, prefix)


def load_configs(params_path, run: str | None = None):
    """(PoseStageConfig, AdaptStageConfig) from a params.yaml; with `run`, the `pose` section with
    `pose_runs.<run>` merged over it (as the pose stage's --run), its `adapt` subsection included:
    e.g. the reverse study, another pretrained run adapted to another target rig."""
    from pipeline.pose.stage import PoseStageConfig, read_params, run_section

    p = Path(params_path)
    # read_params: missing/unreadable file named; run_section: an unknown run named
    pose = dict(run_section(read_params(p), run, p) or {})
    adapt_section = pose.pop("adapt", None)
    try:
        return PoseStageConfig.from_dict(pose), AdaptStageConfig.from_dict(adapt_section)
    except ValueError as e:
        raise UserError(f"{p}: {e}" + (f" (run {run})" if run else "")) from None


def _detector(pose_cfg):
    from pipeline.detect import ClusterDetector, DetectorConfig, load_detector

    if pose_cfg.detector_checkpoint:
        if not Path(pose_cfg.detector_checkpoint).is_file():
            raise UserError(f"pose.detector_checkpoint: {pose_cfg.detector_checkpoint} not found "
                            "(run the detect_train stage, or set it to '' for the clustering baseline)")
        return load_detector(pose_cfg.detector_checkpoint), f"detector {pose_cfg.detector_checkpoint}"
    return ClusterDetector(DetectorConfig()), "clustering baseline"


def _open(path, what):
    from sim.dataset import SimDataset

    if not Path(path).is_dir():
        raise UserError(f"pose.adapt.{what}: {path} not found (simulate the target split first)")
    return SimDataset(path)


def check_checkpoint(path, pose_cfg, variant: str):
    """The checkpoint's estimator; a one-line error naming the file when it holds another network,
    variant or grid than the `pose` section says (adapting or scoring it would silently use another
    model)."""
    from pipeline.pose.train import load_estimator

    return load_estimator(path, model_cfg=pose_cfg.model_config(variant), cube_cfg=pose_cfg.cube)


def adapt_data(pose_cfg, cfg: AdaptStageConfig, detector) -> tuple[list, dict]:
    """(label-free samples, counts) of `target_data`: the detector's boxes behind its background
    model (a fresh one per sequence), linked to the unordered 2D detections, every sequence's
    persons pooled, then a seeded subset of at most max_persons; what run_adapt trains on."""
    from dataclasses import replace

    from pipeline.adapt.data import target_subset
    from pipeline.detect import covering, rig_area

    datasets = [_open(p, "target_data") for p in cfg.target_paths()]   # every path checked first
    dcfg = cfg.data_config(pose_cfg.crop_enlarge)
    samples, counts = [], {}
    for ds in datasets:
        s, c = target_samples(ds, detector_boxes(covering(detector, rig_area(ds))), replace(dcfg, max_persons=10 ** 9),
                              seed=cfg.seed)
        samples += s
        for k, v in c.items():
            counts[k] = counts.get(k, 0) + v
    samples = target_subset(samples, cfg.max_persons, cfg.seed)
    counts["used"], counts["sequences"] = len(samples), len(datasets)
    return samples, counts


def run_adapt(pose_cfg, cfg: AdaptStageConfig, detector=None, data=None) -> dict:
    """Adapt every variant; returns the summary with {variant: history}. `data`: the result of
    adapt_data for this config, when the caller built it already (the ablation shares it)."""
    from pipeline.adapt.loop import adapt
    from pipeline.threads import torch_threads

    with torch_threads(pose_cfg.torch_threads):
        for v in cfg.variants:   # every input checked before any work
            pre = Path(pose_cfg.out_dir) / f"{v}.pt"
            if not pre.is_file():
                raise UserError(f"{pre}: pretrained checkpoint not found (run the pose pretrain stage)")
            check_checkpoint(pre, pose_cfg, v)
        det, source = (detector, "given") if detector is not None else _detector(pose_cfg)
        samples, counts = data if data is not None else adapt_data(pose_cfg, cfg, det)
        out = {}
        for v in cfg.variants:
            pre = Path(pose_cfg.out_dir) / f"{v}.pt"
            _, hist = adapt(samples, pre, Path(cfg.out_dir) / f"{v}.pt", cfg.adapt_config(),
                            on_epoch_end=_snapshot(cfg, v))
            out[v] = hist
        # label-free: how many views the 2D term averages over (docs/adapt.md, "How many views")
        summary = {"crops": source, **counts, "views_per_joint": round(views_per_joint(samples), 2),
                   "selected_epoch": {v: h[-1]["selected_epoch"] for v, h in out.items() if h},
                   "selected_alpha": {v: h[-1]["selected_alpha"] for v, h in out.items() if h}, "history": out}
        write_json_atomic(Path(cfg.out_dir) / "adapt_log.json", summary, indent=1)
        return summary


def epoch_snapshot_path(cfg: AdaptStageConfig, variant: str, epoch: int) -> Path:
    """The adapted weights after `epoch` (0-based), for the per-epoch test curve of evaluate."""
    return Path(cfg.out_dir) / "epochs" / f"{variant}_epoch{epoch + 1:02d}.pt"


def _snapshot(cfg: AdaptStageConfig, variant: str):
    def save(epoch, est, bank):
        from pipeline.pose.train import save_checkpoint

        path = epoch_snapshot_path(cfg, variant, epoch)
        save_checkpoint(path, est, None, epoch, [])
        return {}
    return save


def test_samples(ds, detector, pose_cfg, cfg: AdaptStageConfig):
    """Labelled test persons: detector boxes on each frame, linked to the unordered 2D detections
    like the adaptation data (no ground-truth grouping), then matched to labelled persons for the
    error only. Returns (samples with joints15, counts; with the split's rig name as test_rig)."""
    from pipeline.detect.background import sequence_detector
    from pipeline.detect.track import gated_assignment

    from pipeline.detect import covering, rig_area

    # ds is one sequence: its static background removed; the grid covers its rig's area
    detector = sequence_detector(covering(detector, rig_area(ds)))
    dcfg = cfg.data_config(pose_cfg.crop_enlarge)
    counts, out = {"persons": 0, "matched": 0, "links": 0, "wrong_links": 0, "missed_links": 0}, []
    for i in range(len(ds)):
        free, lab = ds.frame(i, labels=False), ds.frame(i, labels=True)
        boxes = detector(np.asarray(free.points, np.float32), np.asarray(free.point_intensity, np.float32)).boxes
        samples = frame_samples(free, boxes, dcfg, counts)
        labelled = [p for p in range(len(lab.boxes)) if np.isfinite(lab.joints15[p]).all()]
        counts["persons"] += len(labelled)
        if not samples:
            continue
        # a sample is the person its linked 2D detections show: a detector box straddling two
        # persons is linked (consistently over the views) to one of them, and its pose is that
        # person's, so matching by box centre alone would score it against the other; the
        # position is the skeleton triangulated from the links (box centre when fewer than two
        # views are linked), and the labelled persons' is their joints' centre; both bird's-eye
        pos = np.stack([linked_position(s) for s in samples])
        truth = np.stack([np.nanmean(lab.joints15[p], axis=0)[:2] for p in labelled])
        pairs = gated_assignment(np.linalg.norm(pos[:, None] - truth[None], axis=-1), pose_cfg.detector_match_m)
        for s_idx, g in pairs:
            s = samples[s_idx]
            s.joints15 = np.asarray(lab.joints15[labelled[g]], np.float64)
            s.meta["label_index"] = int(labelled[g])   # for the ground-truth-box twin (gt_box_samples)
            _count_links(s.det2d, lab.det2d[labelled[g]], counts)
            out.append(s)
    counts["matched"] = len(out)
    counts["test_rig"] = getattr(ds, "rig_name", None)
    if not out:
        raise UserError(f"{cfg.test_data}: the detector matched no labelled person")
    if len(out) > cfg.max_test_persons:
        from sim.rng import rng_for

        keep = np.sort(rng_for(cfg.seed, "adapt_test_subset").choice(len(out), cfg.max_test_persons, replace=False))
        out = [out[k] for k in keep]
    return out, counts


def gt_box_samples(ds, samples, pose_cfg) -> list:
    """The second figure's inputs: each test sample of test_samples again, with the cube and LiDAR
    crop of its labelled person's ground-truth box instead of the detector's, and the same linked
    2D detections, cameras and label; so the two figures differ by the crops only (DLT, which reads
    the 2D detections alone, is the same on both)."""
    from sim.persons import build_person_samples

    out, frames = [], {}
    for s in samples:
        fi = int(s.frame_index)
        if fi not in frames:
            frames = {fi: ds.frame(fi, labels=True)}   # samples come in frame order: one frame held
        lab = frames[fi]
        twin, _ = build_person_samples(list(lab.cameras), s.det2d[None], points=lab.points,
                                       boxes=lab.boxes[[s.meta["label_index"]]], joints15=s.joints15[None],
                                       person_ids=[s.person_id], frame_index=fi, enlarge=pose_cfg.crop_enlarge)
        twin[0].meta = {**twin[0].meta, "views": s.meta.get("views")}
        out.append(twin[0])
    return out


def linked_position(sample) -> np.ndarray:
    """Bird's-eye position (2,) of a label-free sample: the centre of the joints triangulated from
    its linked 2D detections (DLT, undistorted), else its box centre."""
    from pipeline.adapt.association import skeleton_position

    pos = skeleton_position(sample.cameras, sample.det2d)
    return pos if np.isfinite(pos).all() else np.asarray(sample.meta["box"][:2], np.float64)


def _count_links(linked, truth, counts: dict, tol_px: float = 5.0) -> None:
    """Score the label-free association against the simulator's grouping (evaluation only): per
    view, a link is wrong when the linked detection is not the person's own (median keypoint
    distance > tol_px), missed when the person was detected but nothing was linked."""
    for v in range(min(len(linked), len(truth))):
        has_l, has_t = np.isfinite(linked[v, :, 0]).any(), np.isfinite(truth[v, :, 0]).any()
        if has_l:
            counts["links"] = counts.get("links", 0) + 1
            d = np.linalg.norm(linked[v, :, :2] - truth[v, :, :2], axis=-1)
            d = d[np.isfinite(d)]
            if not has_t or not len(d) or np.median(d) > tol_px:
                counts["wrong_links"] = counts.get("wrong_links", 0) + 1
        elif has_t:
            counts["missed_links"] = counts.get("missed_links", 0) + 1


def _report(pred, gt) -> dict:
    from pipeline.metrics import mpjpe, pa_mpjpe

    return {"mpjpe": round(mpjpe(pred, gt), 2), "pa_mpjpe": round(pa_mpjpe(pred, gt), 2)}


def entropy_analysis(joints, entropy, gt, grid: int, lambdas=(1, 2, 3, 4, 5, 6, 7, 8, 10, 12.48)) -> dict:
    """How well the maximum joint entropy flags bad poses: Spearman correlation of per-person max
    entropy with per-person MPJPE, and per lambda (64^3 nats, scaled to `grid` as the L3D gate is)
    the fraction of persons kept and their MPJPE (mm)."""
    from scipy.stats import spearmanr

    from pipeline.adapt.losses import entropy_threshold

    err = 1000 * np.nanmean(np.linalg.norm(joints - gt, axis=-1), axis=-1)
    hmax = entropy.max(-1)
    rho = spearmanr(hmax, err).statistic if len(err) > 2 else float("nan")
    rows = []
    for lam in lambdas:
        keep = hmax < entropy_threshold(lam, grid)
        rows.append({"lambda": float(lam), "threshold_nats": round(entropy_threshold(lam, grid), 3),
                     "kept_fraction": round(float(keep.mean()), 4),
                     "kept_mpjpe": round(float(err[keep].mean()), 2) if keep.any() else None})
    return {"spearman_max_entropy_vs_mpjpe": round(float(rho), 4), "persons": int(len(err)),
            "by_lambda": rows}


def run_evaluate(pose_cfg, cfg: AdaptStageConfig, detector=None, data=None, gt_data=None) -> dict:
    """Score DLT, direct, adapted and oracle on `test_data` (see the module docstring), on the
    detector's crops and, as a second figure (`gt_boxes`), on the same persons' ground-truth-box
    crops. `data`: (samples, counts) of test_samples for this config, when the caller built them
    already; `gt_data`: their gt_box_samples then (None: no second figure)."""
    from pipeline.baselines.dlt import triangulate_joints
    from pipeline.pose.predict import predict_many
    from pipeline.pose.train import load_checkpoint, load_estimator
    from pipeline.threads import torch_threads

    with torch_threads(pose_cfg.torch_threads):
        det, source = (detector, "given") if detector is not None else _detector(pose_cfg)
        if data is None:
            ds = _open(cfg.test_data, "test_data")
            samples, counts = test_samples(ds, det, pose_cfg, cfg)
            gt_data = gt_box_samples(ds, samples, pose_cfg) if cfg.gt_boxes != "none" else None
        else:
            samples, counts = data
        gt = np.stack([s.joints15 for s in samples])
        dlt = np.stack([triangulate_joints(s.cameras, s.det2d) for s in samples])
        variants, analysis, persons = {}, {}, ["variant,model,person,max_entropy,mpjpe"]
        per_person = lambda j: 1000 * np.nanmean(np.linalg.norm(j - gt, axis=-1), axis=-1)   # noqa: E731
        models, selected, alphas = {}, {}, {}   # (variant, name) -> checkpoint, every one checked before any work
        for v in cfg.variants:
            for name, path in (("direct", Path(pose_cfg.out_dir) / f"{v}.pt"),
                               ("adapted", Path(cfg.out_dir) / f"{v}.pt"),
                               ("oracle", Path(cfg.oracle_dir or ".") / f"{v}.pt")):
                if name == "oracle" and not cfg.oracle_dir:
                    continue
                if not path.is_file():
                    how = ("the in-rig pose run of the target rig, pose.adapt.oracle_dir" if name == "oracle"
                           else "`python -m pipeline.adapt.stage adapt`")
                    raise UserError(f"{path}: checkpoint not found (run {how})")
                models[(v, name)] = check_checkpoint(path, pose_cfg, v)
                if name == "adapted":   # the held-out views' choice (AdaptConfig.select): -1 = pretrained
                    ck = load_checkpoint(path)
                    selected[v], alphas[v] = ck.get("selected_epoch"), ck.get("selected_alpha", 1.0)
        # test-time views as in the pose stage's evaluation (pose.tta_views), so the target figures
        # compare with the in-rig tables; one encoding of each batch and view serves every model
        preds = predict_many(models, samples, tta_views=pose_cfg.tta_views)
        for v in cfg.variants:
            # DLT is scored on the joints it places (seen in two views): say on how many
            rows = {"dlt": {**_report(dlt, gt), "triangulated_fraction": triangulated_fraction(dlt)}}
            for (mv, name), (joints, entropy) in preds.items():
                if mv != v:
                    continue
                rows[name] = {**_report(joints, gt), "mean_max_entropy": round(float(entropy.max(-1).mean()), 3)}
                if name in ("direct", "adapted"):
                    analysis.setdefault(v, {})[name] = entropy_analysis(joints, entropy, gt, pose_cfg.cube.grid)
                    persons += [f"{v},{name},{i},{h:.4f},{e:.2f}" for i, (h, e) in
                                enumerate(zip(entropy.max(-1), per_person(joints)))]
            variants[v] = rows
        table = {"target": variants[cfg.variants[0]], "variants": variants}
        if gt_data is not None:
            # the same persons, models and test-time views on ground-truth-box crops
            gt_variants = cfg.variants[:1] if cfg.gt_boxes == "first" else cfg.variants
            gt_preds = predict_many({k: m for k, m in models.items() if k[0] in gt_variants}, gt_data,
                                    tta_views=pose_cfg.tta_views)
            gt_rows = {v: {"dlt": variants[v]["dlt"],
                           **{name: _report(joints, gt) for (mv, name), (joints, _) in gt_preds.items() if mv == v}}
                       for v in gt_variants}
            table["gt_boxes"] = {"target": gt_rows[cfg.variants[0]], "variants": gt_rows}
        table["config"] = {"variant": cfg.variants[0], "test_persons": len(samples), "crops": source,
                           **counts, "epochs": cfg.epochs, "terms": list(cfg.terms),
                           "tta_views": pose_cfg.tta_views, "grid": pose_cfg.cube.grid,
                           # label-free, of the test persons' links: docs/adapt.md, "How many views"
                           "views_per_joint": round(views_per_joint(samples), 2),
                           # per variant, the adapted weights kept: (1 - alpha) x pretrained + alpha x
                           # the weights of the epoch (0-based; -1 = the pretrained ones) (pose.adapt.select,
                           # mix_alphas; docs/adapt.md, "Held-out views")
                           "select": cfg.select, "selected_epoch": selected, "selected_alpha": alphas}
        write_json_atomic(cfg.metrics, table)
        log = Path(cfg.out_dir) / "adapt_log.json"
        if log.is_file():   # per adaptation epoch: pseudo-labels kept (the bank's gate), test MPJPE
            hist = json.loads(log.read_text()).get("history", {})
            snaps = {(v, h["epoch"]): epoch_snapshot_path(cfg, v, h["epoch"]) for v in analysis for h in hist.get(v, [])}
            # the weights after each epoch on the test persons (one view), one encoding for all
            snap_models = {k: load_estimator(p) for k, p in snaps.items() if p.is_file()}
            snap_preds = predict_many(snap_models, samples) if snap_models else {}
            for v in analysis:
                rows = []
                for h in hist.get(v, []):
                    row = {"epoch": h["epoch"], "kept_pseudo_labels": h["kept_pseudo_labels"],
                           "persons": h["persons"], "mean_max_entropy": h["mean_max_entropy"]}
                    if (v, h["epoch"]) in snap_preds:
                        row["test_mpjpe"] = _report(snap_preds[(v, h["epoch"])][0], gt)["mpjpe"]
                    rows.append(row)
                analysis[v]["epochs"] = rows
        write_json_atomic(entropy_metrics_path(cfg), analysis)
        write_text_atomic(persons_csv_path(cfg), "\n".join(persons) + "\n")
        write_plot_tables(cfg, analysis)
        return table


def entropy_metrics_path(cfg: AdaptStageConfig) -> Path:
    """metrics/adapt.json -> metrics/adapt_entropy.json (beside the main metrics)."""
    p = Path(cfg.metrics)
    return p.with_name(p.stem + "_entropy" + p.suffix)


def write_plot_tables(cfg: AdaptStageConfig, analysis: dict) -> None:
    """The entropy analysis as flat CSVs for DVC plots, beside the metrics: <stem>_lambda.csv
    (variant, model, lambda, kept_fraction, kept_mpjpe) and <stem>_epochs.csv (variant, epoch,
    kept_pseudo_labels, mean_max_entropy, test_mpjpe)."""
    p = Path(cfg.metrics)
    lam = ["series,variant,model,lambda,kept_fraction,kept_mpjpe"]
    ep = ["variant,epoch,kept_pseudo_labels,mean_max_entropy,test_mpjpe"]
    for v, a in analysis.items():
        for model in ("direct", "adapted"):
            for r in a.get(model, {}).get("by_lambda", []):
                kept = "" if r["kept_mpjpe"] is None else r["kept_mpjpe"]
                lam.append(f"{v}_{model},{v},{model},{r['lambda']},{r['kept_fraction']},{kept}")
        for r in a.get("epochs", []):
            ep.append(f"{v},{r['epoch'] + 1},{r['kept_pseudo_labels']},{r['mean_max_entropy']:.4f},"
                      f"{r.get('test_mpjpe', '')}")
    write_text_atomic(p.with_name(p.stem + "_lambda.csv"), "\n".join(lam) + "\n")
    write_text_atomic(p.with_name(p.stem + "_epochs.csv"), "\n".join(ep) + "\n")


def persons_csv_path(cfg: AdaptStageConfig) -> Path:
    """metrics/adapt.json -> metrics/adapt_persons.csv: per test person and model (direct, adapted)
    its maximum joint entropy and MPJPE (mm), for the entropy-vs-error scatter (DVC plots)."""
    p = Path(cfg.metrics)
    return p.with_name(p.stem + "_persons.csv")


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.adapt.stage", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("command", choices=["adapt", "evaluate"])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--run", default=None, help="pose_runs.<RUN> over the pose section (as the pose stage's --run)")
    args = ap.parse_args(argv)
    pose_cfg, cfg = load_configs(args.params, args.run)
    if args.command == "adapt":
        summary = run_adapt(pose_cfg, cfg)
        left = summary.get("samples", summary["used"]) - summary["used"]
        print(f"adapt: {summary['used']} target persons ({summary['boxes']} boxes; "
              f"{summary.get('no_detections', 0)} without 2D detections, {summary.get('few_points', 0)} "
              f"with too few points skipped; "
              + (f"{left} left out by the seeded subset of pose.adapt.max_persons {cfg.max_persons}; " if left else "")
              + f"a detected joint in {summary['views_per_joint']:.1f} views on average) -> {cfg.out_dir}")
    else:
        table = run_evaluate(pose_cfg, cfg)
        from pipeline.metrics import figures_line

        for name, r in table["target"].items():
            print(figures_line(name, r))


if __name__ == "__main__":
    main()
