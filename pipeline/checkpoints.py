"""Checkpoint files of this project (detector and pose estimator): one writer, atomic and
byte-deterministic, and one reader that turns a missing, empty, truncated or foreign file into a
one-line sim.errors.UserError naming it.

torch.load always runs with weights_only=True: a checkpoint holding pickled code is refused."""
from __future__ import annotations

import re
import sys
from pathlib import Path

from sim.errors import UserError


def _canonical(obj):
    """`obj` with every string (dict keys and values, in dicts, lists and tuples) replaced by its
    interned copy. Why: pickle writes a string once and refers back to it for the same object,
    so equal strings that are one object in one run (a loss's literal key every epoch) and two
    objects in another (the first epoch's key read back from the checkpoint a run resumed from)
    gave other bytes for the same content. Interned, equal strings are always one object."""
    if isinstance(obj, str):
        return sys.intern(obj)
    if isinstance(obj, dict):
        return {_canonical(k): _canonical(v) for k, v in obj.items()}
    if type(obj) in (list, tuple):
        return type(obj)(_canonical(v) for v in obj)
    return obj


def save_checkpoint_file(obj, path) -> None:
    """torch.save `obj` to `path` atomically (a temporary file in the same folder, then
    os.replace: a crash leaves the previous file intact) and with the same bytes for the same
    content, also for a run resumed from an earlier checkpoint (_canonical). Why through a file object: given a path, torch names the records inside the zip after
    the file (here the temporary name, which holds the process id), so every run wrote other bytes
    and DVC saw a changed output, rerunning every stage downstream."""
    import torch

    from sim.atomic import atomic_path

    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        torch.save(_canonical(obj), f)


def load_checkpoint_file(path, kind: str, required=(), map_location="cpu") -> dict:
    """The dict stored in `path`; `kind` ("detector", "pose") names what was expected in errors
    and `required` lists keys such a checkpoint must hold."""
    import pickle
    import zipfile

    import torch

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: {kind} checkpoint not found" + (" (it is a folder)" if path.is_dir() else ""))
    size = path.stat().st_size
    if size == 0:
        raise UserError(f"{path}: empty file, not a {kind} checkpoint")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as err:          # weights_only refused a payload or the bytes
        reason = str(err).splitlines()[0] if str(err) else "not a torch file"
        raise UserError(f"{path}: not a {kind} checkpoint (refused by torch.load(weights_only=True): "
                        f"{reason[:160]})") from None
    except (RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile, KeyError, AttributeError) as err:
        try:
            with open(path, "rb") as f:
                head = f.read(4)
        except OSError as e:
            raise UserError(f"{path}: unreadable {kind} checkpoint ({e.strerror})") from None
        if head != b"PK\x03\x04" and head[:1] != b"\x80":   # torch.save's zip archive, or its legacy pickle
            raise UserError(f"{path}: not a {kind} checkpoint ({size} bytes that do not start as a "
                            "torch.save file)") from None
        # torch's reason without its C++ source location ("[enforce fail at inline_container.cc:N] . ")
        reason = re.sub(r"^\[enforce fail at [^\]]*\]\s*\.?\s*", "", " ".join(str(err).split())).split(". ")[0]
        reason = reason or type(err).__name__    # (its first sentence: the rest is miniz's advice)
        raise UserError(f"{path}: a truncated or damaged {kind} checkpoint, or a zip archive torch.save did not "
                        f"write ({size} bytes; torch.load: {reason[:200]})") from None
    if not isinstance(state, dict):
        raise UserError(f"{path}: not a {kind} checkpoint (holds a {type(state).__name__}, not a dict)")
    missing = [k for k in required if k not in state]
    if missing:
        raise UserError(f"{path}: not a {kind} checkpoint (lacks {', '.join(repr(k) for k in missing)}; "
                        f"holds {', '.join(repr(k) for k in sorted(map(str, state)))})")
    return state
