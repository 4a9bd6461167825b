"""A copy of a simulated dataset whose 2D detections come from the embedded 2D estimator run on its
rendered images, instead of the simulator's noise model (`labels.det2d_source: estimator`).

    python -m pipeline.pose2d.fill DATASET --out NEW [--threads 2]

The simulator never imports the model runtime; this pipeline command does the estimator's part:
for every frame, each person's ground-truth box gives the crops (pipeline.pose2d.source), and the
estimator's poses replace `views.det2d` (the same (P, V, 15, 3) layout, full-resolution pixels,
NaN and score 0 where a view or joint was dropped). The unordered per-view lists
(`detections.parquet`) are rebuilt from them: every person-view with at least 4 joints, in person
order, and no false positives (the crops come from the true boxes). Every other table is copied
unchanged. meta.json records `config.labels.det2d_source: estimator`, its fingerprint is
recomputed from that config, and every shard gets new checksums (sim.verify passes on the copy).

The copy is written under a temporary name next to NEW and renamed into place once complete, so NEW
is a whole dataset or absent; DATASET is only read. Needs full-resolution images for the
estimator's accuracy (`render.scale=1.0`, docs/pose.md); a dataset without images is refused.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

import numpy as np

from sim.atomic import remove_dead_temporaries, temp_name
from sim.dataset import DatasetError
from sim.errors import UserError, cli_entry

MIN_JOINTS = 4   # as the simulator's detections: fewer joints in a view is no detection


def _shard_tables(ds, shard: int, estimator) -> dict:
    """All tables of one shard, with det2d from the estimator and the detections rebuilt."""
    import pyarrow.parquet as pq

    from pipeline.pose2d.source import estimate_sim_frame
    from sim import shards

    d = ds.root / shards.shard_name(shard)
    tables = {name: pq.read_table(d / f"{name}.parquet") for name in shards.TABLES
              if name != "detections"}
    views = tables["views"].to_pydict()
    det_col = np.array(views["det2d"], dtype=np.float32).reshape(-1, 15, 3)
    row_of = {(f, p, v): k for k, (f, p, v) in enumerate(zip(views["frame"], views["person"], views["view"]))}
    lo = shard * ds.shard_frames
    detections = {"frame": [], "view": [], "index": [], "det2d": []}
    for i in range(lo, min(lo + ds.shard_frames, len(ds))):
        fr = ds.frame(i, labels=True)
        det = estimate_sim_frame(estimator, fr).det2d.astype(np.float32)       # (P, V, 15, 3)
        for p, pid in enumerate(fr.person_ids):
            for v in range(len(fr.cameras)):
                k = row_of.get((i, int(pid), v))
                if k is None:
                    raise DatasetError(f"{d / 'views.parquet'}: no row for frame {i}, person {pid}, view {v}")
                det_col[k] = det[p, v]
        for v in range(len(fr.cameras)):
            found = [det[p, v] for p in range(len(fr.person_ids)) if (det[p, v, :, 2] > 0).sum() >= MIN_JOINTS]
            for n, kp in enumerate(found):
                detections["frame"].append(i)
                detections["view"].append(v)
                detections["index"].append(n)
                detections["det2d"].append(kp.reshape(45))
    views["det2d"] = det_col.reshape(-1, 45)
    tables["views"] = shards.make_table("views", views)
    detections["det2d"] = np.asarray(detections["det2d"], dtype=np.float32).reshape(-1, 45)
    tables["detections"] = shards.make_table("detections", detections)
    return tables   # write_shard checks every table against the documented schema


def fill(dataset, out, estimator=None, threads: int = 2) -> Path:
    """Write the estimator-filled copy of `dataset` to `out` (see the module docstring)."""
    from sim import shards
    from sim.dataset import SimDataset
    from sim.generate import fingerprint_of

    dataset, out = Path(dataset), Path(out)
    if out.exists():
        raise UserError(f"--out {out}: exists; name a new folder")
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: {out.parent} is not a folder")
    ds = SimDataset(dataset, verify=True)
    if not ds.meta.get("images", False):
        raise DatasetError(f"{dataset}: written without images (render.enabled=false); nothing to estimate on")
    if ds.meta.get("config", {}).get("labels", {}).get("det2d_source") == "estimator":
        raise DatasetError(f"{dataset}: its 2D detections already come from the estimator")
    if estimator is None:
        from pipeline.pose2d.estimator import BlazePoseEstimator

        estimator = BlazePoseEstimator(num_threads=threads)
    remove_dead_temporaries(out.parent, f".{out.name}")   # copies of killed runs
    tmp = out.parent / temp_name(f".{out.name}")
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        tmp.mkdir()
        n_shards = -(-len(ds) // ds.shard_frames)
        for s in range(n_shards):
            shards.write_shard(tmp, s, _shard_tables(ds, s, estimator))
        meta = {k: v for k, v in ds.meta.items() if k not in ("checksums", "meta_sha256")}
        config = json.loads(json.dumps(meta["config"]))
        config.setdefault("labels", {})["det2d_source"] = "estimator"
        meta.update(config=config, fingerprint=fingerprint_of(config),
                    checksums=shards.shard_checksums(tmp, n_shards))
        shards.write_meta(tmp / "meta.json", meta)
        os.replace(tmp, out)
    except OSError as e:
        raise DatasetError(f"{e.filename or out}: cannot write the dataset ({e.strerror or e})") from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return out


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pipeline.pose2d.fill", description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--out", required=True, help="the new dataset folder (must not exist)")
    ap.add_argument("--threads", type=int, default=2, help="estimator threads")
    args = ap.parse_args(argv)
    out = fill(args.dataset, args.out, threads=args.threads)
    print(f"written: {out} (2D detections from the estimator)")


if __name__ == "__main__":
    main()
