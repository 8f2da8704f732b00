#!/usr/bin/env bash
# The main job: set-up if needed, then the paper's three validation cases on the full ROS 2 node graph
# (separate processes, lockstep sim time, recorded to MCAP bags), analysis of the bags, a markdown report
# with figures under bags/, and the metrics table on stdout.
#   scripts/demo.sh              all three cases
#   scripts/demo.sh case1        one case (case1 | case2 | arm)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
cd "$ROOT"
cases=("${@:-case1 case2 arm}")
read -r -a cases <<< "${cases[*]}"
declare -A scen=([case1]=case1_constrained [case2]=case2_disturbance [arm]=arm_square)
for c in "${cases[@]}"; do
  s="${scen[$c]:-}"
  if [ -z "$s" ]; then echo "[demo] unknown case '$c' (case1 | case2 | arm)" >&2; exit 2; fi
  echo "[demo] running $s on the node graph"
  python scripts/run.py "config/scenarios/$s.yaml"
done
python scripts/report.py "${cases[@]}"
