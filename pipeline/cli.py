"""Checks shared by the pipeline's command-line entry points (each `main` is wrapped with
sim.errors.cli_entry: a UserError prints `error: <msg>` and exits 2)."""
from __future__ import annotations

from pathlib import Path

from sim.errors import UserError


def _check_under_a_folder(path: Path, option: str) -> None:
    """The nearest existing parent of `path` is a folder (the output can be created there)."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UserError(f"{option} {path}: {parent} is a file, not a folder")
            return


def check_output_path(path, option: str) -> Path:
    """An output file the command will write (atomically, folders created): refused before any
    work when it names a folder or lies under an existing file, so nothing is computed in vain."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{option} {path}: is a folder, expected a file name")
    _check_under_a_folder(path, option)
    return path


def check_output_folder(path, option: str) -> Path:
    """An output folder the command will write files into: refused before any work when it is a
    file or lies under one."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path}: is a file, expected a folder")
    _check_under_a_folder(path, option)
    return path


def check_outside(path, source, option: str) -> Path:
    """An output that must not lie in the input folder `source` (its files would be mixed with the
    input's, and some read back as input: an overlay named like a frame's image)."""
    path, root = Path(path).resolve(), Path(source).resolve()
    if path == root or root in path.parents:
        raise UserError(f"{option} {path}: inside the input folder {root}; write the outputs elsewhere")
    return path


def parse_frames(text: str | None, option: str = "--frames") -> list[int] | None:
    """'0-99', '0,5,7', '3' or a mix ('0-9,20') -> the frame numbers, each once, in time order;
    None -> None (all)."""
    if text is None:
        return None
    out: list[int] = []
    try:
        for part in str(text).split(","):
            a, _, b = part.strip().partition("-")
            out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    except ValueError:
        raise UserError(f"{option}: expected e.g. 0-99 or 0,5,7, got {text!r}") from None
    if not out:
        raise UserError(f"{option}: no frame in {text!r}")
    return sorted(set(out))


def select_frames(text: str, have: list[int], source, option: str = "--frames") -> list[int]:
    """A sequence's frames: 'all' -> every frame of `have` (the source's frames, in time order), else
    parse_frames(text), each of which the source must hold (DatasetError naming the first it lacks)."""
    from sim.dataset import DatasetError
    if not have:
        raise DatasetError(f"{option}: {source} holds no frames")
    if text.strip() == "all":
        return list(have)
    frames = parse_frames(text, option)
    missing = sorted(set(frames) - set(have))
    if missing:
        raise DatasetError(f"{option}: {source} has no frame {missing[0]} ({len(have)} frames, "
                           f"{have[0]} to {have[-1]})")
    return frames
