"""Checks shared by the pipeline's command-line entry points (each `main` is wrapped with
sim.errors.cli_entry: a UserError prints `error: <msg>` and exits 2)."""
from __future__ import annotations

from pathlib import Path

from sim.errors import UserError


def check_output_path(path, option: str) -> Path:
    """An output file the command will write (atomically, folders created): refused before any
    work when it names a folder or lies under an existing file, so nothing is computed in vain."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{option} {path}: is a folder, expected a file name")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UserError(f"{option} {path}: {parent} is a file, not a folder")
            break
    return path
