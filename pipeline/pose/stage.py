"""DVC stage entry points of the pose estimator.

    python -m pipeline.pose.stage pretrain --params params.yaml [--run NAME]
    python -m pipeline.pose.stage evaluate --params params.yaml [--run NAME]

Both read the `pose` section of params.yaml (PoseStageConfig; every key optional, unknown keys are
an error) and the simulated datasets through sim.dataset.SimDataset. Training crops use
ground-truth boxes with centre jitter (`box_jitter`), as imperfect as a detector's; evaluation uses
the detection stage's boxes when `detector_checkpoint` is set (the default study: PointPillars from
`detect_train`), each matched to a labelled person, and ground-truth boxes otherwise.
pretrain writes <out_dir>/<variant>.pt for every variant; evaluate writes `metrics` (JSON: MPJPE,
PA-MPJPE, root-relative MPJPE per method: the variants and the DLT baseline) and `per_joint_csv`
(long format: method, joint, mpjpe, pa_mpjpe, rr_mpjpe) for DVC plots.

`--run NAME` trains / evaluates another run of the same method: the `pose` section with the keys
of `pose_runs.NAME` replaced (nested sections merged key by key), e.g. the panoptic rig trained and
tested in-rig with its own data, checkpoints and metrics:

    pose_runs:
      panoptic: {train_data: data/sim/target_train, test_data: data/sim/target_test,
                 out_dir: data/pose_panoptic, metrics: metrics/pose_panoptic.json, ...}
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pipeline.baselines.dlt import triangulate_joints
from pipeline.cli import check_output_path
from pipeline.detect.track import match_boxes
from pipeline.metrics import pose_report, triangulated_fraction
from pipeline.pose.nets import MODALITIES, PoseModelConfig
from pipeline.pose.predict import predict_many_views
from pipeline.pose.samples import PersonSample, samples_from_frame, seeded_subset
from pipeline.pose.train import AugmentConfig, TrainConfig, fit_many, load_estimator
from pipeline.pose.volume import CubeConfig
from pipeline.threads import torch_threads
from sim.atomic import write_json_atomic, write_text_atomic
from sim.config import SIM_ROOT
from sim.typed_config import ConfigError, build_dataclass, path_list, read_params
from sim.dataset import DatasetError
from sim.errors import cli_entry, one_line
from sim.rng import rng_for
from sim.stage import merge_mappings
from sim.skeleton import JOINTS15


@dataclass
class PoseStageConfig:
    model: str = "fast"                      # key of pipeline.pose.nets.MODELS
    width: int = 16                          # fast net channel width
    beta: float = 100.0                      # soft-argmax beta
    variants: list = field(default_factory=lambda: list(MODALITIES))
    cube: CubeConfig = field(default_factory=CubeConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    train_data: str | list = f"{SIM_ROOT}/train"   # one dataset directory or a list of them
    test_data: str = f"{SIM_ROOT}/test"
    out_dir: str = "data/pose"
    metrics: str = "metrics/pose.json"
    per_joint_csv: str = "metrics/pose_per_joint.csv"
    max_train_persons: int = 400             # CPU budget: persons drawn (seeded) from train_data
    max_test_persons: int = 400
    box_jitter: float = 0.05                 # m, std of the GT box centre jitter for crops
    # evaluate: crops from this PointPillars checkpoint when set (the study's detector), matched
    # to ground-truth persons by bird's-eye centre distance <= detector_match_m; "" = GT boxes
    detector_checkpoint: str = ""
    detector_match_m: float = 0.5
    crop_enlarge: float = 0.2                # m, box enlargement when cropping points
    # evaluate: test-time views per person averaged (pipeline.pose.predict; 1 = plain prediction)
    tta_views: int = 1
    torch_threads: int = 0                   # 0 = the caller's count (the default study pins 2)
    # pretrain: start each variant from <init_dir>/<variant>.pt (fine-tuning, e.g. an in-rig run
    # started from the weights trained on another rig); "" = from scratch. A checkpoint of another
    # model, grid or variant is refused with one line naming the file
    init_dir: str = ""

    def __post_init__(self):
        self.validate()

    def validate(self):
        PoseModelConfig(name=self.model, width=self.width, beta=self.beta)
        bad = [v for v in self.variants if v not in MODALITIES]
        if bad or not self.variants:
            raise ValueError(f"variants: must be a non-empty subset of {list(MODALITIES)}, got {self.variants}")
        for k in ("max_train_persons", "max_test_persons"):
            if getattr(self, k) < 1:
                raise ValueError(f"{k}: must be >= 1, got {getattr(self, k)}")
        self.train_paths()
        if not self.detector_match_m > 0:
            raise ValueError(f"detector_match_m: must be > 0, got {self.detector_match_m}")
        if not isinstance(self.tta_views, int) or self.tta_views < 1:
            raise ValueError(f"tta_views: must be an integer >= 1, got {self.tta_views!r}")
        if self.box_jitter < 0 or self.crop_enlarge < 0:
            raise ValueError("box_jitter/crop_enlarge: must be >= 0")
        if not isinstance(self.init_dir, str):
            raise ValueError(f"init_dir: must be a folder of checkpoints or '' (from scratch), got {self.init_dir!r}")

    def train_paths(self) -> list:
        return path_list(self.train_data, "train_data")

    def model_config(self, variant: str) -> PoseModelConfig:
        return PoseModelConfig(name=self.model, modality=variant, width=self.width, beta=self.beta)

    @classmethod
    def from_dict(cls, d: dict | None) -> "PoseStageConfig":
        """Build from the `pose` mapping with the project's typed loader (sim.typed_config: unknown
        keys, types, nested sections, validate()); every problem is a ConfigError naming the key."""
        if isinstance(d, dict) and "adapt" in d:
            # pose.adapt: the adaptation stage's own section (pipeline.adapt.stage validates it)
            d = {k: v for k, v in d.items() if k != "adapt"}
        return build_dataclass(cls, d, "pose")

    def to_dict(self) -> dict:
        return asdict(self)


def run_section(data: dict, run: str | None, where) -> dict | None:
    """The `pose` mapping of a params dict, with `pose_runs.<run>` merged over it when `run` is
    given (ConfigError naming the key when that run does not exist)."""
    pose = data.get("pose")
    if run is None:
        return pose
    runs = data.get("pose_runs") or {}
    if not isinstance(runs, dict) or run not in runs:
        known = sorted(runs) if isinstance(runs, dict) else []
        raise ConfigError(f"{where}: pose_runs.{run}: no such run (known: {known})")
    over = runs[run]
    if not isinstance(over, dict):
        raise ConfigError(f"{where}: pose_runs.{run}: must be a mapping of pose keys, got {type(over).__name__}")
    return merge_mappings(pose if isinstance(pose, dict) else {}, over)


def load_stage_config(params_path, run: str | None = None) -> PoseStageConfig:
    """The `pose` section of a params.yaml (with `pose_runs.<run>` over it when `run` is given).
    A missing file is an error; a missing section means all defaults."""
    p = Path(params_path)
    section = run_section(read_params(p), run, p)
    try:
        return PoseStageConfig.from_dict(section)
    except ConfigError as err:
        raise ConfigError(f"{p}: {one_line(err)}" + (f" (run {run})" if run else "")) from None


def _open_dataset(path):
    from sim.dataset import SimDataset

    return SimDataset(path)


def dataset_samples(ds, max_persons: int, seed: int, box_jitter: float, enlarge: float,
                    purpose: str) -> list[PersonSample]:
    """Per-person labelled samples from every frame of a dataset (any object with len() and
    frame(i, labels=True)) or of a list of datasets, then a seeded subset of at most
    `max_persons`."""
    samples = []
    for d, one in enumerate(ds if isinstance(ds, (list, tuple)) else [ds]):
        for i in range(len(one)):
            frame = one.frame(i, labels=True)
            if frame.boxes is None or len(frame.boxes) == 0:
                continue
            for s in samples_from_frame(frame, enlarge=enlarge, box_jitter=box_jitter,
                                        rng=rng_for(seed, purpose, d, i)):
                if s.joints15 is not None and np.isfinite(s.joints15).any():
                    samples.append(s)
    if not samples:
        raise DatasetError(f"{purpose}: the dataset holds no labelled persons")
    return seeded_subset(samples, max_persons, seed, purpose)


def detected_samples(ds, detector, max_persons: int, seed: int, enlarge: float, max_dist: float,
                     purpose: str) -> tuple[list[PersonSample], dict]:
    """Test samples cropped by `detector` (points -> Detections): each detection matched to a
    labelled person (`match_boxes`) becomes that person's sample, with its 2D detections and 3D
    label; then a seeded subset of at most `max_persons`. Also returns the counts (persons,
    matched, missed, unmatched detections) so the pose metrics say how many people they cover."""
    from pipeline.detect import covering, rig_area
    from pipeline.detect.background import sequence_detector
    from pipeline.detect.train import frame_arrays

    # ds is one sequence: its static background removed; the grid covers its rig's area
    detector = sequence_detector(covering(detector, rig_area(ds)))
    samples, counts = [], {"persons": 0, "matched": 0, "missed": 0, "false_detections": 0}
    num_points = 0
    for i in range(len(ds)):
        frame = ds.frame(i, labels=True)
        points, intensity, gt = frame_arrays(frame, name=f"test frame {i}")
        num_points += len(points)
        labelled = [p for p in range(len(gt)) if frame.joints15 is not None
                    and np.isfinite(frame.joints15[p]).any()]
        det = detector(points, intensity)
        pairs = [(d, g) for d, g in match_boxes(det.boxes, gt, max_dist) if g in labelled]
        counts["persons"] += len(labelled)
        counts["matched"] += len(pairs)
        counts["missed"] += len(labelled) - len(pairs)
        counts["false_detections"] += len(det.boxes) - len(pairs)
        if not pairs:
            continue
        samples += samples_from_frame(frame, boxes=det.boxes[[d for d, _ in pairs]], enlarge=enlarge,
                                      persons=[g for _, g in pairs])
    if not samples:
        why = ("; the split holds no LiDAR point (a rig of camera-only nodes): the detector needs one, "
               "evaluate on ground-truth boxes instead (pose.detector_checkpoint: '')") if not num_points else ""
        raise DatasetError(f"{purpose}: the detector matched no labelled person in the test split{why}")
    return seeded_subset(samples, max_persons, seed, purpose), counts


def training_samples(cfg: PoseStageConfig, ds=None) -> list[PersonSample]:
    ds = ds if ds is not None else [_open_dataset(p) for p in cfg.train_paths()]
    return dataset_samples(ds, cfg.max_train_persons, cfg.train.seed, cfg.box_jitter,
                           cfg.crop_enlarge, "pose_train_crops")


def pretrain(cfg: PoseStageConfig, ds=None) -> dict[str, list[float]]:
    """Train every variant; returns the loss history per variant."""
    with torch_threads(cfg.torch_threads):
        return _pretrain(cfg, ds)


def _pretrain(cfg: PoseStageConfig, ds) -> dict[str, list[float]]:
    if Path(cfg.out_dir).exists() and not Path(cfg.out_dir).is_dir():
        raise ConfigError(f"pose.out_dir: {cfg.out_dir} is a file, expected a folder")
    samples = training_samples(cfg, ds)
    # all variants in lockstep: each augmented batch is encoded once (encoding dominates on CPU)
    models = {v: (cfg.model_config(v), Path(cfg.out_dir) / f"{v}.pt") for v in cfg.variants}
    out = fit_many(samples, models, cfg.cube, cfg.train, cfg.augment, init=init_checkpoints(cfg))
    return {v: hist for v, (_, hist) in out.items()}


def init_checkpoints(cfg: PoseStageConfig) -> dict:
    """{variant: <init_dir>/<variant>.pt} for fine-tuning (empty without init_dir); every file
    checked before any training (a missing one named)."""
    if not cfg.init_dir:
        return {}
    init = {v: Path(cfg.init_dir) / f"{v}.pt" for v in cfg.variants}
    for v, path in init.items():
        if not path.is_file():
            raise ConfigError(f"pose.init_dir: {path} not found (the {v} checkpoint to start from)")
    return init


def evaluate(cfg: PoseStageConfig, ds=None) -> dict:
    """Evaluate every trained variant and the DLT baseline on the test split; write the files."""
    with torch_threads(cfg.torch_threads):
        return _evaluate(cfg, ds)


def _evaluate(cfg: PoseStageConfig, ds) -> dict:
    check_output_path(cfg.metrics, "pose.metrics")
    check_output_path(cfg.per_joint_csv, "pose.per_joint_csv")
    # the checkpoints first: a missing one, or one of another grid or variant, fails before any work
    estimators = {v: load_estimator(Path(cfg.out_dir) / f"{v}.pt", model_cfg=cfg.model_config(v),
                                    cube_cfg=cfg.cube) for v in cfg.variants}
    detector = None
    if cfg.detector_checkpoint:
        from pipeline.detect import load_detector

        if not Path(cfg.detector_checkpoint).is_file():
            raise ConfigError(f"pose.detector_checkpoint: {cfg.detector_checkpoint} not found "
                              "(run the detect_train stage, or set it to '' for ground-truth boxes)")
        detector = load_detector(cfg.detector_checkpoint)
    ds = ds if ds is not None else _open_dataset(cfg.test_data)
    crops = {"source": "ground-truth boxes", "box_jitter_m": cfg.box_jitter}
    if detector is not None:
        samples, counts = detected_samples(ds, detector, cfg.max_test_persons, cfg.train.seed + 1,
                                           cfg.crop_enlarge, cfg.detector_match_m, "pose_test_crops")
        crops = {"source": f"detector {cfg.detector_checkpoint}", "match_m": cfg.detector_match_m, **counts}
    else:
        samples = dataset_samples(ds, cfg.max_test_persons, cfg.train.seed + 1, cfg.box_jitter,
                                  cfg.crop_enlarge, "pose_test_crops")
    gt = np.stack([s.joints15 for s in samples])
    results, per_joint = {}, []
    # the one-view figure is the averaged pass's first view (no second pass)
    predictions, single = predict_many_views(estimators, samples, tta_views=cfg.tta_views)
    for variant in cfg.variants:
        pred, ent = predictions[variant]
        rep = pose_report(pred, gt)
        rep["mean_entropy"] = float(ent.mean())
        if cfg.tta_views > 1:  # the one-view figure too, so the effect of TTA stays visible
            rep["mpjpe_single_view"] = pose_report(single[variant][0], gt)["mpjpe"]
        results[variant] = rep
    dlt = np.stack([triangulate_joints(s.cameras, s.det2d) for s in samples])
    results["dlt"] = pose_report(dlt, gt)
    results["dlt"]["triangulated_fraction"] = triangulated_fraction(dlt)
    table = {}
    for method, rep in results.items():
        for joint in JOINTS15:
            row = rep["per_joint"][joint]
            per_joint.append({"method": method, "joint": joint, **{k: round(v, 2) for k, v in row.items()}})
        table[method] = {k: round(v, 2) if isinstance(v, float) else v
                         for k, v in rep.items() if k != "per_joint"}
    if "fused" in table and "camera_only" in table:
        # the fusion check: what the LiDAR adds over the camera evidence alone (< 0: it helps)
        table["fused_minus_camera_only_mm"] = round(table["fused"]["mpjpe"] - table["camera_only"]["mpjpe"], 2)
    table["config"] = {"model": cfg.model, "grid": cfg.cube.grid, "epochs": cfg.train.epochs,
                       "tta_views": cfg.tta_views,
                       "test_persons": len(samples), "crops": crops,
                       # the rig the figures are on: the report's tables name it from here
                       "test_rig": getattr(ds, "rig_name", None)}
    write_json_atomic(cfg.metrics, table)
    lines = ["method,joint,mpjpe,pa_mpjpe,rr_mpjpe"] + [
        f"{r['method']},{r['joint']},{r['mpjpe']},{r['pa_mpjpe']},{r['rr_mpjpe']}" for r in per_joint]
    write_text_atomic(cfg.per_joint_csv, "\n".join(lines) + "\n")
    return table


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.pose.stage", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("command", choices=["pretrain", "evaluate"])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--run", default=None, help="a run of `pose_runs` in the params file (its keys over `pose`)")
    args = ap.parse_args(argv)
    cfg = load_stage_config(args.params, args.run)
    if args.command == "pretrain":
        hist = pretrain(cfg)
        for v, h in hist.items():
            print(f"{v}: final train L1 {1000 * h[-1]:.1f} mm")
    else:
        table = evaluate(cfg)
        from pipeline.metrics import figures_line

        for m in [*cfg.variants, "dlt"]:
            print(figures_line(m, table[m]))


if __name__ == "__main__":
    main()
