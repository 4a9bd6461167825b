"""The loss ablation of the adaptation (issue 10; the paper's ablation on BasketBallSync):

    python -m pipeline.adapt.ablation --params params.yaml [--variant fused]

adapts the pretrained `variant` to the target rig with each subset of the loss terms, exactly as
the adapt stage does with `pose.adapt.terms` set to that subset (same target persons, seed, epochs
and weights), and once more with all terms but plain views in the steps (`augment` off), into
<pose.adapt.out_dir>_ablation/<name>/, scores each on the target test split like evaluate_target
(same persons, detector crops; the samples are built once) and writes metrics/adapt_ablation.json:

    {"2d": {"mpjpe", "pa_mpjpe", "mean_max_entropy", "selected_epoch", "selected_alpha"}, "2d_3d": ..., "2d_prior": ..., "all": ...,
     "all_plain_views": ..., "direct": ..., "dlt": ..., "config": {...}}

Run by experiments/adapt_ablation/dvc.yaml (not part of the default `dvc repro`: four more
adaptations). Each adaptation resumes per epoch like the stage's.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from sim.atomic import write_json_atomic
from sim.errors import cli_entry

# name -> the adapt stage's settings that differ: the loss-term subsets (the paper's ablation), and
# the stage's loss without random views in the steps (pose.adapt.augment, on in the stage)
ABLATIONS = {"2d": {"terms": ["2d"]}, "2d_3d": {"terms": ["2d", "3d"]}, "2d_prior": {"terms": ["2d", "prior"]},
             "all": {"terms": ["2d", "3d", "prior"]},
             "all_plain_views": {"terms": ["2d", "3d", "prior"], "augment": False}}


def ablation_configs(cfg, variant: str) -> dict:
    """name -> the adapt stage's config with those settings, its own out_dir and metrics."""
    root = Path(cfg.out_dir + "_ablation")
    return {name: replace(cfg, **{k: list(v) if isinstance(v, list) else v for k, v in over.items()},
                          variants=[variant], out_dir=str(root / name),
                          metrics=str(root / name / "adapt.json"), oracle_dir="")
            for name, over in ABLATIONS.items()}


def run_ablation(pose_cfg, cfg, variant: str = "fused", out: str | None = None, detector=None) -> dict:
    from pipeline.adapt.stage import _detector, _open, adapt_data, run_adapt, run_evaluate, test_samples
    from pipeline.threads import torch_threads

    with torch_threads(pose_cfg.torch_threads):   # the samples are built once and shared by every row
        det = detector if detector is not None else _detector(pose_cfg)[0]
        train = adapt_data(pose_cfg, cfg, det)
        test = test_samples(_open(cfg.test_data, "test_data"), det, pose_cfg, cfg)
    table = {}
    for name, c in ablation_configs(cfg, variant).items():
        run_adapt(pose_cfg, c, detector=det, data=train)
        r = run_evaluate(pose_cfg, c, detector=det, data=test)
        # with the weights the stage's selection kept (pose.adapt.select, mix_alphas): (1 - alpha) x
        # pretrained + alpha x the epoch's (-1 = the pretrained ones)
        table[name] = {**r["target"]["adapted"], "selected_epoch": r["config"]["selected_epoch"].get(variant),
                       "selected_alpha": r["config"]["selected_alpha"].get(variant)}
        if name == "all":
            table["direct"], table["dlt"] = r["target"]["direct"], r["target"]["dlt"]
            table["config"] = {**r["config"], "variant": variant, "settings": ABLATIONS}
    out = Path(out or Path(cfg.metrics).with_name(Path(cfg.metrics).stem + "_ablation.json"))
    write_json_atomic(out, table)
    return table


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.adapt.ablation", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--variant", default="fused", choices=["fused", "camera_only"])
    ap.add_argument("--out", default=None, help="default: metrics/adapt_ablation.json beside pose.adapt.metrics")
    args = ap.parse_args(argv)
    from pipeline.adapt.stage import load_configs

    pose_cfg, cfg = load_configs(args.params)
    table = run_ablation(pose_cfg, cfg, args.variant, args.out)
    for name in ABLATIONS:
        print(f"{name}: MPJPE {table[name]['mpjpe']:.1f} mm, PA-MPJPE {table[name]['pa_mpjpe']:.1f} mm")


if __name__ == "__main__":
    main()
