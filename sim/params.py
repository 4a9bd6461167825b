"""Write params.yaml as the composition of conf/ (exactly what `dvc exp run` writes with Hydra
enabled), so plain `dvc repro` and `dvc exp run -S ...` see the same parameters.

    python -m sim.params            # rewrite params.yaml
    python -m sim.params --check    # exit 1 if params.yaml is out of date
    python -m sim.params --out params_pose_long.yaml +experiment=pose_long   # a composed variant
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def compose_params(overrides=()) -> str:
    from dvc.utils.hydra import compose_and_dump

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "params.yaml"
        compose_and_dump(out, str(ROOT / "conf"), None, "config", str(ROOT / ".dvc"), list(overrides))
        return out.read_text()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--out", default=None, help="file to write (default: the committed params.yaml)")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. +experiment=pose_long")
    args = ap.parse_args(argv)
    from sim.config import ConfigError, check_group_overrides

    try:
        check_group_overrides(args.overrides)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)
    text = compose_params(args.overrides)
    target = Path(args.out) if args.out else ROOT / "params.yaml"
    if args.check:
        if not target.exists() or target.read_text() != text:
            print("params.yaml differs from the composition of conf/; run: python -m sim.params", file=sys.stderr)
            sys.exit(1)
        return
    target.write_text(text)
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
