"""Does the adaptation generalise, or fit the persons it adapts on? Adapt on N target persons,
score every epoch on those persons and on the held-out test persons.

    python -m pipeline.analysis.adapt_fit --params params.yaml --sequences 1 5 --persons 80 400 --epochs 8 4

For each run (S sequences, N persons, E epochs), adapts the study's pretrained fused network
(pose.out_dir) with the study's adaptation settings (pose.adapt) on the first N persons of a
seeded draw from the first S adaptation sequences (pose.adapt.target_data), then after every epoch predicts (one view) both those N
persons and the target test persons (pose.adapt.test_data) and prints / writes the MPJPE (mm) of
each. The adaptation never reads labels (pipeline.adapt.loop reads no joints15); the adaptation
persons' labels are read here only to score them: they are the detector's boxes matched to
labelled persons, as the test persons are (pipeline.adapt.stage.test_samples), so boxes on no
person are left out of this analysis where the stage keeps them. It is the command behind
docs/adapt.md's "How much target data". Checkpoints go to data/analysis/adapt_fit/ (resumable;
one per adaptation config). Another config: a params file composed with overrides, e.g.
`python -m sim.params --out /tmp/p.yaml pose.adapt.lr=3e-4`, then `--params /tmp/p.yaml`.
"""
from __future__ import annotations

import argparse
import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim.atomic import write_json_atomic
from sim.errors import UserError, cli_entry


def _mpjpe(joints, samples) -> float:
    gt = np.stack([s.joints15 for s in samples])
    return round(float(1000 * np.nanmean(np.linalg.norm(joints - gt, axis=-1))), 2)


def run(params: str, persons: list[int], epochs: list[int], variant: str = "fused",
        out_root: str = "data/analysis/adapt_fit", sequences: list[int] | None = None) -> dict:
    from pipeline.adapt.loop import adapt
    from pipeline.adapt.stage import _detector, _open, load_configs, test_samples
    from pipeline.pose.predict import predict_many
    from pipeline.pose.train import load_estimator
    from pipeline.threads import torch_threads
    from sim.rng import rng_for

    if len(epochs) not in (1, len(persons)):
        raise UserError(f"--epochs: one count, or one per --persons entry ({len(persons)}), got {len(epochs)}")
    pose_cfg, cfg = load_configs(params)
    paths = cfg.target_paths()
    sequences = list(sequences or [len(paths)])
    if len(sequences) not in (1, len(persons)) or not all(1 <= k <= len(paths) for k in sequences):
        raise UserError(f"--sequences: one count or one per --persons entry, each in 1..{len(paths)} "
                        f"(pose.adapt.target_data), got {sequences}")
    pretrained = Path(pose_cfg.out_dir) / f"{variant}.pt"
    if not pretrained.is_file():
        raise UserError(f"{pretrained}: pretrained checkpoint not found (run the pose pretrain stage)")
    with torch_threads(pose_cfg.torch_threads):
        det, _ = _detector(pose_cfg)
        pools = [test_samples(_open(path, "target_data"), det, pose_cfg, replace(cfg, max_test_persons=10 ** 9))[0]
                 for path in paths[:max(sequences)]]
        test, _ = test_samples(_open(cfg.test_data, "test_data"), det, pose_cfg, cfg)
        direct = load_estimator(pretrained)
        base = predict_many({"d": direct}, test)["d"][0]
        result = {"variant": variant, "pool_persons": [len(p) for p in pools], "test_persons": len(test),
                  "direct_test_mpjpe": _mpjpe(base, test), "runs": {}}
        print(f"adapt_fit: {[len(p) for p in pools]} labelled adaptation persons, {len(test)} test persons; "
              f"direct transfer on the test persons {result['direct_test_mpjpe']} mm (one view)")
        per = lambda v: v * len(persons) if len(v) == 1 else v   # noqa: E731
        for n, ep, k in zip(persons, per(list(epochs)), per(sequences)):
            pool = [s for p in pools[:k] for s in p]
            if not 1 <= n <= len(pool):
                raise UserError(f"--persons: {n} is outside 1..{len(pool)} (the first {k} sequences' persons)")
            order = rng_for(cfg.seed, "adapt_fit_subset").permutation(len(pool))
            subset = [pool[i] for i in np.sort(order[:n])]
            rows = [{"epoch": 0, "adapt_mpjpe": _mpjpe(predict_many({"d": direct}, subset)["d"][0], subset),
                     "test_mpjpe": result["direct_test_mpjpe"]}]

            def score(epoch, est, bank, subset=subset, rows=rows):
                est.eval()
                p = predict_many({"a": est}, subset + test)["a"][0]
                rows.append({"epoch": epoch + 1, "adapt_mpjpe": _mpjpe(p[:len(subset)], subset),
                             "test_mpjpe": _mpjpe(p[len(subset):], test)})
                print(f"adapt_fit: {n} persons, epoch {epoch + 1}: on them {rows[-1]['adapt_mpjpe']} mm, "
                      f"on the test persons {rows[-1]['test_mpjpe']} mm", flush=True)
                return {k: rows[-1][k] for k in ("adapt_mpjpe", "test_mpjpe")}

            acfg = cfg.adapt_config()
            acfg.epochs = int(ep)
            # one checkpoint per adaptation config (a params file with another lr or loss resumes
            # its own run, not another's): the config's fingerprint in the name
            tag = hashlib.sha1(json.dumps(acfg.fingerprint(), sort_keys=True).encode()).hexdigest()[:8]
            out = Path(out_root) / f"{variant}_{k}seq_{n}_{tag}.pt"
            _, hist = adapt(subset, pretrained, out, acfg, on_epoch_end=score)
            # a resumed run scored its earlier epochs before: take them from its history
            result["runs"][f"{k}x{n}"] = [rows[0]] + [{"epoch": h["epoch"] + 1, "adapt_mpjpe": h.get("adapt_mpjpe"),
                                                   "test_mpjpe": h.get("test_mpjpe")} for h in hist]
    return result


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pipeline.analysis.adapt_fit", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--persons", type=int, nargs="+", default=[80, 400])
    ap.add_argument("--sequences", type=int, nargs="+", default=None,
                    help="per run, how many of target_data's sequences to draw from (default all)")
    ap.add_argument("--epochs", type=int, nargs="+", default=[4])
    ap.add_argument("--variant", default="fused", choices=["fused", "camera_only"])
    ap.add_argument("--out", default="metrics/adapt_fit.json")
    a = ap.parse_args(argv)
    result = run(a.params, a.persons, a.epochs, a.variant, sequences=a.sequences)
    write_json_atomic(a.out, result)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
