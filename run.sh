#!/usr/bin/env bash
# The two Quickstart commands:  ./run.sh repro   (the default study through DVC)
#                               ./run.sh test    (the test suite)
set -euo pipefail
cd "$(dirname "$0")"
scripts/setup.sh
export PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
export PATH="$PWD/.venv/bin:$PATH"   # stage commands call `python` from the venv
case "${1:-}" in
  repro) shift; exec .venv/bin/dvc repro "$@" ;;
  test)  shift; exec .venv/bin/python -m pytest "$@" ;;
  *) echo "usage: ./run.sh repro|test [args...]" >&2; exit 2 ;;
esac
