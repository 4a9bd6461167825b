"""Check a dataset's files: `python -m sim.verify DIR [DIR ...]`.

Every shard file is compared with the sha256 that meta.json records for it (the writer lists
them once the dataset is complete; each shard also carries its own `checksums.json`, written with
it), meta.json with its own digest, and each table's schema with the documented one. Prints one
line per bad file, `<path>: <what is wrong>`, and exits 1 if there is any (0 and one `ok:` line
per dataset otherwise; 2 for a path that is not a folder). `SimDataset(root, verify=True)` runs
the same checks when it opens a dataset.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from sim.errors import UserError, cli_entry
from sim.shards import CHECKSUMS, TABLES, file_sha256, schema_problem, shard_name


def _manifest(d: Path, problems: list[str]) -> dict | None:
    path = d / CHECKSUMS
    try:
        manifest = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        problems.append(f"{path}: missing (a shard of a writer without checksums, or damaged)")
        return None
    except (OSError, ValueError) as e:
        problems.append(f"{path}: unreadable or not JSON ({type(e).__name__})")
        return None
    if not isinstance(manifest, dict) or not all(isinstance(v, str) for v in manifest.values()):
        problems.append(f"{path}: expected {{file name: sha256}}")
        return None
    return manifest


def _check_table(path: Path, name: str) -> str | None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError) as e:
        return f"not a readable Parquet file ({' '.join(str(e).split())[:160]})"
    return schema_problem(name, schema)


def _full_read(path: Path) -> str | None:
    """Without a recorded checksum: read every page (their CRCs are checked)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        pq.read_table(path, page_checksum_verification=True)
    except (pa.ArrowException, OSError) as e:
        return f"corrupt Parquet data ({' '.join(str(e).split())[:160]})"
    return None


def verify_shard(root, index: int, recorded: dict | None) -> list[str]:
    """One message per bad file of shard `index` under `root`, each naming the file; [] if all
    good. Each table is compared with meta.json's `recorded` sha256 (None: the dataset is not
    finished, then with the shard's own manifest; neither: every page's CRC is read) and its
    schema with the documented one. Serves `python -m sim.verify` and the generator's check of a
    dataset it is rerun into."""
    problems: list[str] = []
    d = Path(root) / shard_name(index)
    manifest = _manifest(d, problems)
    for name in TABLES:
        path = d / f"{name}.parquet"
        key = f"{shard_name(index)}/{name}.parquet"
        if not path.is_file():
            problems.append(f"{path}: missing")
            continue
        expected = recorded.get(key) if recorded is not None else None
        if expected is None and manifest is not None:
            expected = manifest.get(f"{name}.parquet")
        if recorded is not None and manifest is not None and \
                manifest.get(f"{name}.parquet") != recorded.get(key):
            problems.append(f"{d / CHECKSUMS}: {name}.parquet: disagrees with meta.json")
        if expected is None:
            problem = _check_table(path, name) or _full_read(path)
            if problem:
                problems.append(f"{path}: {problem}")
            continue
        if file_sha256(path) != expected:
            problems.append(f"{path}: content changed (its sha256 differs from the recorded one)")
            continue
        problem = _check_table(path, name)
        if problem:
            problems.append(f"{path}: {problem}")
    return problems


def verify_dataset(root) -> list[str]:
    """One message per bad file of the dataset under `root`, each naming the file; [] if all good."""
    from sim.dataset import DatasetError, read_meta

    root = Path(root)
    meta_path = root / "meta.json"
    try:
        meta, _ = read_meta(meta_path)
    except DatasetError as e:
        return [str(e)]
    problems: list[str] = []
    recorded = meta.get("checksums")
    if recorded is not None and not isinstance(recorded, dict):
        return [f"{meta_path}: checksums: expected {{file: sha256}}"]
    if recorded is None:
        problems.append(f"{meta_path}: no checksums recorded (generation not finished, or written "
                        "before checksums: rerun the generator with the same config to complete it)")
    n_shards = -(-meta["num_frames"] // meta["shard_frames"])
    for i in range(n_shards):
        d = root / shard_name(i)
        if not d.is_dir():
            lo = i * meta["shard_frames"]
            problems.append(f"{d}: shard missing (frames {lo}-{min(meta['num_frames'], lo + meta['shard_frames']) - 1})")
            continue
        problems += verify_shard(root, i, recorded)
    return problems


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+", help="dataset folders (holding meta.json)")
    args = ap.parse_args(argv)
    bad = 0
    for root in map(Path, args.datasets):
        if not root.is_dir():
            raise UserError(f"{root}: not a folder")
        problems = verify_dataset(root)
        for p in problems:
            print(" ".join(p.split()))
        bad += len(problems)
        if not problems:
            # the shards' tables only (not those of a leftover `shard-00002.tmp/`)
            files = sum(1 for p in root.glob("shard-*/*.parquet") if not p.parent.name.endswith(".tmp"))
            print(f"ok: {root} ({files} table files, checksums match)")
    if bad:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
