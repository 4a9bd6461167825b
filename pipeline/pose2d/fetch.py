"""Set-up step (scripts/setup.sh): put the pinned BlazePose model file in place, or check it.

    python -m pipeline.pose2d.fetch [--check] [--path FILE]

Downloads the npm package tarball only when the file is missing or its sha256 is wrong; a hash
mismatch of the download is a one-line error naming it. (A module of its own so that running it
does not re-import the package's model module.)"""
from __future__ import annotations

import argparse

from pipeline.pose2d.model import NPM_TARBALL, MODEL_FILE, ModelFileError, default_path, fetch, model_path
from sim.errors import cli_entry


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pipeline.pose2d.fetch",
                                 description="Check (or, at set-up, fetch) the BlazePose model file.")
    ap.add_argument("--check", action="store_true", help="only check the file; never download")
    ap.add_argument("--path", default=None, help=f"model file (default {default_path()})")
    args = ap.parse_args(argv)
    if not args.check:
        try:
            p = fetch(args.path)
        except OSError as e:  # network or disk: name what failed, one line
            raise ModelFileError(f"{NPM_TARBALL}: could not fetch {MODEL_FILE} ({e})") from None
    p = model_path(args.path)
    print(f"{p}: sha256 ok")


if __name__ == "__main__":
    main()
