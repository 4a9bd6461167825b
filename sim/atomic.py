"""Atomic file writes for every output of the project (dataset metadata, checkpoints, metrics):
write to a temporary file in the same folder, then one os.replace, so a crash never leaves a
half-written file under the real name. The temporary name ends in `.tmp` and carries the process
id and the host (`<name>.<pid>@<host>.tmp`, temp_name), so parallel or DDP processes, on one
machine or several sharing a file system, never share one; the next write of the same file removes
those of this machine's processes that are gone (killed before they could clean up). Another
machine's are kept: whether their process lives cannot be told from here."""
from __future__ import annotations

import json
import math
import os
import socket
from contextlib import contextmanager
from pathlib import Path


def fsync_path(path) -> None:
    """fsync a file or a folder (its entries: a rename in it); ignored where the file system
    cannot (some network and FUSE mounts refuse fsync on folders)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


_HOST = socket.gethostname() or "localhost"


def temp_name(name: str) -> str:
    """The temporary name this process writes `name` under: `<name>.<pid>@<host>.tmp`."""
    return f"{name}.{os.getpid()}@{_HOST}.tmp"


def _dead_local(token: str) -> bool:
    """Whether a temporary's `<pid>@<host>` (or, as written before the host was recorded, `<pid>`)
    is a process of this machine that is gone."""
    pid, at, host = token.partition("@")
    if not pid.isdigit() or (at and host != _HOST):
        return False        # not this writer's name, or another machine's writer: kept
    return int(pid) != os.getpid() and not _running(int(pid))


def remove_dead_temporaries(folder, prefix: str) -> list[str]:
    """Remove `<prefix>.<pid>@<host>.tmp` (temp_name) files or folders in `folder` whose process,
    one of this machine's, is gone: the temporaries of runs killed before they could clean up
    (SIGKILL, power loss, an OOM kill), which nothing would ever finish. A live process's temporary
    (a parallel writer) is kept, and so is another machine's. Returns the names removed."""
    import shutil

    removed = []
    try:
        entries = [e for e in os.scandir(folder) if e.name.startswith(prefix + ".") and e.name.endswith(".tmp")]
    except OSError:
        return removed
    for entry in entries:
        if not _dead_local(entry.name[len(prefix) + 1:-len(".tmp")]):
            continue
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path, ignore_errors=True)
        else:
            Path(entry.path).unlink(missing_ok=True)
        removed.append(entry.name)
    return removed


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:     # another user's process
        return True
    return True


@contextmanager
def atomic_path(path):
    """Yield a temporary path to write; on success it replaces `path`, on error it is removed.
    Temporaries of `path` left by killed processes are removed first (remove_dead_temporaries)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_dead_temporaries(path.parent, path.name)
    tmp = path.with_name(temp_name(path.name))
    try:
        yield tmp
        fsync_path(tmp)            # the content is on disk before the name points at it
        os.replace(tmp, path)
        fsync_path(path.parent)    # and the rename too (a power loss keeps the old or the new file)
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
