"""Where the report's inputs are (from params.yaml, through the stages' own config loaders, so a
path is defined once) and how they are read: a missing file is None (the report writes a note in
its place); a file that exists but is not what its command writes is a UserError naming it."""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from sim.errors import UserError, one_line


@dataclass
class Inputs:
    """Every path the report reads, and the settings it quotes."""
    detect: Path
    detect_pr: Path
    pose: Path
    pose_per_joint: Path
    pose_panoptic: Path
    pose_panoptic_per_joint: Path
    adapt: Path
    adapt_entropy: Path
    adapt_persons: Path
    adapt_ablation: Path
    random_rigs_panoptic: Path
    random_rigs_basketball: Path
    params: Path
    pose_checkpoint: Path            # the fused model, projected onto the test frame
    detector_checkpoint: Path | None
    test_data: Path                  # the source rig's test split (images)
    target_test_data: Path           # the target rig's test split
    source_rig: str                  # the rigs' names, from those splits' meta.json or split config
    target_rig: str
    crop_enlarge: float
    detector_match_m: float
    entropy_lambda: float
    licampose_examples: Path | None  # ../shared/licampose_examples (the real BasketBall frame)


def beside(path, suffix: str) -> Path:
    """metrics/adapt.json -> metrics/adapt<suffix> (the adaptation stage's files sit beside it)."""
    p = Path(path)
    return p.with_name(p.stem + suffix)


# where the default study's runs write, for the notes when params.yaml does not (yet) define them
RUN_DEFAULTS = {"panoptic": "metrics/pose_panoptic.json", "random_rigs": "metrics/pose_random_rigs_panoptic.json",
                "random_rigs_on_basketball": "metrics/pose_random_rigs_basketball.json"}


def _run_paths(params: Path, runs: dict, run: str):
    """(metrics, per_joint_csv) of `pose_runs.<run>`; the default study's names when params.yaml
    has no such run (then absent, and the report says which command writes them)."""
    from pipeline.pose.stage import load_stage_config

    if run not in runs:
        return Path(RUN_DEFAULTS[run]), beside(RUN_DEFAULTS[run], "_per_joint.csv")
    cfg = load_stage_config(params, run)
    return Path(cfg.metrics), Path(cfg.per_joint_csv)


def resolve_inputs(params_path, detect_metrics="metrics/detect.json", detect_pr="metrics/detect_pr.csv",
                   licampose_examples=None) -> Inputs:
    from pipeline.adapt.stage import entropy_metrics_path, load_configs
    from sim.typed_config import read_params

    params = Path(params_path)
    pose_cfg, adapt_cfg = load_configs(params)   # errors name the file and key
    data = read_params(params)
    runs = data.get("pose_runs") or {}
    runs = runs if isinstance(runs, dict) else {}
    pan, pan_joint = _run_paths(params, runs, "panoptic")
    rr_pan, _ = _run_paths(params, runs, "random_rigs")
    rr_bb, _ = _run_paths(params, runs, "random_rigs_on_basketball")
    examples = Path(licampose_examples) if licampose_examples else None
    from pipeline.report.scenes import rig_name

    test_data, target_test_data = Path(pose_cfg.test_data), Path(adapt_cfg.test_data)
    return Inputs(
        detect=Path(detect_metrics), detect_pr=Path(detect_pr),
        pose=Path(pose_cfg.metrics), pose_per_joint=Path(pose_cfg.per_joint_csv),
        pose_panoptic=pan, pose_panoptic_per_joint=pan_joint,
        adapt=Path(adapt_cfg.metrics), adapt_entropy=entropy_metrics_path(adapt_cfg),
        adapt_persons=beside(adapt_cfg.metrics, "_persons.csv"),
        adapt_ablation=beside(adapt_cfg.metrics, "_ablation.json"),
        random_rigs_panoptic=rr_pan, random_rigs_basketball=rr_bb, params=params,
        pose_checkpoint=Path(pose_cfg.out_dir) / "fused.pt",
        detector_checkpoint=Path(pose_cfg.detector_checkpoint) if pose_cfg.detector_checkpoint else None,
        test_data=test_data, target_test_data=target_test_data,
        source_rig=rig_name(test_data, data, "source"), target_rig=rig_name(target_test_data, data, "target"),
        crop_enlarge=float(pose_cfg.crop_enlarge), detector_match_m=float(pose_cfg.detector_match_m),
        entropy_lambda=float(adapt_cfg.loss.entropy_lambda), licampose_examples=examples)


# --- readers ---------------------------------------------------------------------------------------
def _existing(path) -> Path | None:
    """`path` as a Path when it names an existing file; None for None or an absent file."""
    return Path(path) if path is not None and Path(path).is_file() else None


def read_json(path) -> dict | None:
    """A metrics JSON object, or None when the file does not exist."""
    if (p := _existing(path)) is None:
        return None
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{p}: unreadable ({one_line(e)[:120]})") from None
    except json.JSONDecodeError as e:
        raise UserError(f"{p}: corrupt JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(doc, dict):
        raise UserError(f"{p}: expected a JSON object, got {type(doc).__name__}")
    return doc


def read_csv(path, columns: tuple[str, ...]) -> list[dict] | None:
    """Rows of a CSV file with (at least) `columns`, or None when the file does not exist. Numeric
    columns are the caller's to convert (number())."""
    if (p := _existing(path)) is None:
        return None
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in columns if c not in (reader.fieldnames or [])]
            if missing:
                raise UserError(f"{p}: missing column(s) {', '.join(missing)} (has {reader.fieldnames})")
            return list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise UserError(f"{p}: unreadable CSV ({one_line(e)[:120]})") from None


def number(value, where: str, allow_none: bool = False) -> float | None:
    """A finite-or-NaN float from a JSON/CSV value; anything else is a UserError naming `where`.
    JSON null is a figure the metrics left undefined (sim.atomic.json_text writes NaN as null):
    NaN, or None with `allow_none`."""
    if value is None:
        return None if allow_none else math.nan
    if isinstance(value, bool):
        raise UserError(f"{where}: expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{where}: expected a number, got {value!r}") from None
    if math.isinf(x):
        raise UserError(f"{where}: expected a finite number, got {value!r}")
    return x


def get(doc: dict, path, keys: str, allow_none: bool = False):
    """doc[k1][k2]... for keys "k1.k2...", as a number; a missing key is a UserError naming the
    file and the key (the file is not what its command writes)."""
    node = doc
    for k in keys.split("."):
        if not isinstance(node, dict) or k not in node:
            raise UserError(f"{path}: missing key {keys!r}")
        node = node[k]
    return number(node, f"{path}: {keys}", allow_none=allow_none)


def section(doc: dict, path, keys: str, kind=dict):
    """doc[k1][k2]... that must be a `kind` (dict or list), else a UserError naming file and key."""
    node = doc
    for k in keys.split("."):
        if not isinstance(node, dict) or k not in node:
            raise UserError(f"{path}: missing key {keys!r}")
        node = node[k]
    if not isinstance(node, kind):
        raise UserError(f"{path}: {keys}: expected a {'mapping' if kind is dict else 'list'}, "
                        f"got {type(node).__name__}")
    return node
