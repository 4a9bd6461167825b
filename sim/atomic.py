"""Atomic file writes for every output of the project (dataset metadata, checkpoints, metrics):
write to a temporary file in the same folder, then one os.replace, so a crash never leaves a
half-written file under the real name. The temporary name ends in `.tmp` (and carries the process
id, so parallel or DDP processes never share one); `.tmp` leftovers are what resume logic cleans."""
from __future__ import annotations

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
