"""Parquet shards: the dataset schema and an atomic, resumable writer.

Layout of a dataset directory (documented in docs/dataset.md):
    meta.json                 schema version, rig calibration, config, frame count, shard size
    shard-00000/              one directory per shard of `shard_frames` consecutive frames
        frames.parquet        one row per frame
        points.parquet        one row per LiDAR point
        persons.parquet       one row per (frame, person): 3D joints, box, track id
        views.parquet         one row per (frame, person, camera view): 2D labels, simulated detections
        detections.parquet    one row per (frame, view, detection): the view's 2D detections as an
                              unordered list (no person id; misses, swaps, false positives)
        images.parquet        one row per (frame, view): PNG-encoded RGB and depth (optional)
        checksums.json        sha256 of each table file of the shard (written with the shard)
Every Parquet page carries a CRC (write_page_checksum), and meta.json lists the sha256 of every
shard file once the dataset is complete (`python -m sim.verify DIR` checks them).
A shard is written into `shard-00000.tmp/` and renamed into place in one atomic step, so a shard
directory either exists complete or not at all; an interrupted run leaves only a `.tmp` directory,
which the next run deletes before regenerating that shard.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sim.atomic import fsync_path, write_text_atomic

SCHEMA_VERSION = 1


def _fixed(t, n):
    return pa.list_(t, n)


SCHEMAS: dict[str, pa.Schema] = {
    "frames": pa.schema([("frame", pa.int32()), ("time", pa.float64()), ("num_points", pa.int32()),
                         ("num_people", pa.int16())]),
    "points": pa.schema([("frame", pa.int32()), ("lidar", pa.int16()), ("x", pa.float32()),
                         ("y", pa.float32()), ("z", pa.float32()), ("intensity", pa.float32()),
                         ("time", pa.float32()), ("person", pa.int32()), ("part", pa.int16())]),
    "persons": pa.schema([("frame", pa.int32()), ("person", pa.int32()),
                          ("joints15", _fixed(pa.float32(), 45)), ("coco17", _fixed(pa.float32(), 51)),
                          ("box_cx", pa.float32()), ("box_cy", pa.float32()), ("box_cz", pa.float32()),
                          ("box_l", pa.float32()), ("box_w", pa.float32()), ("box_h", pa.float32()),
                          ("box_yaw", pa.float32()), ("num_points", pa.int32()), ("action", pa.string()),
                          ("height_m", pa.float32()), ("color", _fixed(pa.float32(), 3))]),
    "views": pa.schema([("frame", pa.int32()), ("person", pa.int32()), ("view", pa.int16()),
                        ("joints2d", _fixed(pa.float32(), 30)), ("in_image", _fixed(pa.bool_(), 15)),
                        ("visible", _fixed(pa.bool_(), 15)), ("det2d", _fixed(pa.float32(), 45))]),
    # label-free: what a 2D pose estimator returns per image, without the grouping by true person
    "detections": pa.schema([("frame", pa.int32()), ("view", pa.int16()), ("index", pa.int16()),
                             ("det2d", _fixed(pa.float32(), 45))]),
    "images": pa.schema([("frame", pa.int32()), ("view", pa.int16()), ("width", pa.int32()),
                         ("height", pa.int32()), ("rgb_png", pa.binary()), ("depth_png", pa.binary())]),
}
TABLES = tuple(SCHEMAS)


def schema_problem(name: str, schema: pa.Schema, columns=None) -> str | None:
    """What is wrong with a table's schema against the documented one (the `columns` read, or all):
    a missing column or a column of another type (a fixed-size list of another size included).
    None when it matches; extra columns are allowed."""
    expected = SCHEMAS[name]
    have = {f.name: f.type for f in schema}
    for f in expected:
        if columns is not None and f.name not in columns:
            continue
        if f.name not in have:
            return f"column {f.name!r} missing"
        if have[f.name] != f.type:
            return f"column {f.name!r} has type {have[f.name]}, expected {f.type}"
    return None


def shard_name(index: int) -> str:
    return f"shard-{index:05d}"


def _with_metadata(schema: pa.Schema, table: str) -> pa.Schema:
    return schema.with_metadata({b"licam.schema_version": str(SCHEMA_VERSION).encode(),
                                 b"licam.table": table.encode()})


def make_table(name: str, columns: dict[str, object]) -> pa.Table:
    """Build a table of the documented schema from column arrays (fixed-size lists from 2D arrays)."""
    schema = SCHEMAS[name]
    arrays = []
    for f in schema:
        col = columns[f.name]
        if pa.types.is_fixed_size_list(f.type):
            flat = np.asarray(col, dtype=f.type.value_type.to_pandas_dtype()).reshape(-1)
            arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(flat, type=f.type.value_type),
                                                            f.type.list_size))
        else:
            arrays.append(pa.array(col, type=f.type))
    return pa.Table.from_arrays(arrays, schema=_with_metadata(schema, name))


def meta_digest(meta: dict) -> str:
    """sha256 of meta.json's content (all keys but `meta_sha256`, canonical JSON): a flipped byte
    that still parses (a calibration digit) is caught too."""
    body = {k: v for k, v in meta.items() if k != "meta_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def write_meta(path: Path, meta: dict) -> None:
    """Write a dataset's meta.json atomically, with its own digest as `meta_sha256`."""
    meta = {k: v for k, v in meta.items() if k != "meta_sha256"}
    # indent 1, no final newline: the format every committed dataset's meta.json has (json_text's
    # null for NaN is not needed: the config is validated finite before anything is simulated)
    write_text_atomic(path, json.dumps({**meta, "meta_sha256": meta_digest(meta)}, indent=1))


def shard_checksums(root: Path, num_shards: int) -> dict[str, str]:
    """{"shard-00000/frames.parquet": sha256, ...} from the shards' manifests (for meta.json)."""
    out = {}
    for i in range(num_shards):
        manifest = json.loads((Path(root) / shard_name(i) / CHECKSUMS).read_text())
        out.update({f"{shard_name(i)}/{k}": manifest[k] for k in sorted(manifest)})
    return out


CHECKSUMS = "checksums.json"   # per-shard manifest: {"frames.parquet": "<sha256>", ...}


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def shard_complete(root: Path, index: int) -> bool:
    """All tables and the checksum manifest are there (a shard of a writer without manifests is
    regenerated, so that every shard of a dataset can be verified)."""
    d = Path(root) / shard_name(index)
    return d.is_dir() and all((d / f"{t}.parquet").is_file() for t in TABLES) and (d / CHECKSUMS).is_file()


# The only temporary names this writer creates in a dataset folder: `shard-00000.tmp/` (write_shard)
# and `meta.json.<pid>@<host>.tmp` (sim.atomic.temp_name; `meta.json.<pid>.tmp` before the host was
# recorded). Nothing else is ever deleted, whatever its name.
_OWN_TEMP = re.compile(r"shard-\d{5,}\.tmp|meta\.json\.\d+(@[A-Za-z0-9._-]+)?\.tmp")


def is_own_temp(name: str) -> bool:
    """True for the name of a temporary file or folder this writer creates in a dataset folder."""
    return _OWN_TEMP.fullmatch(name) is not None


def clean_partial(root: Path) -> list[str]:
    """Delete this writer's own leftovers of interrupted writes (see `is_own_temp`) in a dataset
    folder; returns what was removed. Call it only on a folder known to be a dataset."""
    removed = []
    for p in sorted(Path(root).iterdir()):
        if not is_own_temp(p.name):
            continue
        shutil.rmtree(p) if (p.is_dir() and not p.is_symlink()) else p.unlink()
        removed.append(p.name)
    return removed


def write_shard(root: Path, index: int, tables: dict[str, pa.Table], before_commit=None) -> Path:
    """Write all tables of one shard atomically (tmp directory, then one rename). `before_commit`,
    if given, is called just before the rename (a worker checks there that its parent still runs)."""
    root = Path(root)
    final = root / shard_name(index)
    tmp = root / (shard_name(index) + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for name in TABLES:
        table = tables[name]
        if table.schema.remove_metadata() != SCHEMAS[name]:
            raise ValueError(f"write_shard: table {name} does not match the schema")
        # Row groups of one frame's points keep per-frame reads cheap for readers that filter.
        pq.write_table(table, tmp / f"{name}.parquet", compression="zstd",
                       row_group_size=200_000 if name == "points" else None, write_page_checksum=True)
    sums = {f"{name}.parquet": file_sha256(tmp / f"{name}.parquet") for name in TABLES}
    (tmp / CHECKSUMS).write_text(json.dumps(sums, indent=1, sort_keys=True))
    for f in [*(f"{name}.parquet" for name in TABLES), CHECKSUMS, "."]:   # on disk before the rename
        fsync_path(tmp / f)
    if before_commit is not None:
        before_commit()
    if final.exists():  # a complete shard from an earlier run with the same seed: replace it
        shutil.rmtree(final)
    os.replace(tmp, final)
    fsync_path(root)
    return final
