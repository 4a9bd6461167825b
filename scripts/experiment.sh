# Shared by the documented longer runs (pose_long.sh, detect_long.sh, detect_cross_rig.sh);
# sourced, not run. Moves to the repository root and defines:
#   require PATH NAME             stop with one line unless PATH exists (made by ./run.sh repro)
#   compose_and_simulate EXPERIMENT PARAMS SIM_ROOT [overrides...]
#                                 compose +experiment=EXPERIMENT with the user's Hydra overrides
#                                 into PARAMS and simulate its splits under SIM_ROOT (finished
#                                 shards are skipped, so reruns resume); SIM_ROOT may be a key of
#                                 PARAMS' paths section (paths.sim_long), read after composing, so a
#                                 paths.sim_long=... override moves the data and what reads it
#   param PARAMS KEY              print the value of the dotted KEY of PARAMS (paths.sim_long)
#   training_splits PARAMS SIM_ROOT  print SIM_ROOT/<split> for every split of PARAMS but `test`
#                                 and the adaptation study's target rig (`target_*`), sorted by
#                                 name (a stable training order)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PY=.venv/bin/python

require() {
  [ -e "$1" ] || { echo "$2: $1 not found: run ./run.sh repro first" >&2; exit 2; }
}

compose_and_simulate() {
  local experiment=$1 params=$2 sim_root=$3
  shift 3
  $PY -m sim.params --out "$params" +experiment="$experiment" "$@"
  case "$sim_root" in paths.*) sim_root=$(param "$params" "$sim_root") ;; esac
  $PY -m sim.stage --params "$params" --out-root "$sim_root"
}

param() {
  $PY -c '
import sys, yaml
value = yaml.safe_load(open(sys.argv[1]))
for key in sys.argv[2].split("."):
    value = value[key]
print(value)
' "$1" "$2"
}

training_splits() {
  $PY -c '
import sys, yaml
for name in sorted(yaml.safe_load(open(sys.argv[1]))["splits"]):
    if name != "test" and not name.startswith("target_"):
        print(f"{sys.argv[2]}/{name}")
' "$1" "$2"
}
