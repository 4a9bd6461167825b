"""Atomic file writes for every output of the project (dataset metadata, checkpoints, metrics):
write to a temporary file in the same folder, then one os.replace, so a crash never leaves a
half-written file under the real name. The temporary name ends in `.tmp` (and carries the process
id, so parallel or DDP processes never share one); `.tmp` leftovers are what resume logic cleans."""
from __future__ import annotations

import json
import math
import os
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path):
    """Yield a temporary path to write; on success it replaces `path`, on error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text_atomic(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path, obj, indent: int | None = 2) -> None:
    """Write `obj` as JSON (json_text: non-finite floats as null, a final newline) atomically:
    the one writer of every metrics file, log and result the project writes."""
    write_text_atomic(path, json_text(obj, indent=indent))


def json_text(obj, indent: int | None = 2) -> str:
    """JSON text of `obj` (and a final newline) with every non-finite float written as null.
    json.dumps writes NaN and Infinity, which are not JSON: jq, JavaScript and most readers outside
    Python refuse the file. A NaN here is a figure that is not defined (DLT on a one-camera rig, a
    person that could not be placed), and null says so in every language."""
    return json.dumps(_finite_or_null(obj), indent=indent, allow_nan=False) + "\n"


def _finite_or_null(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_null(v) for v in obj]
    return obj
