#!/usr/bin/env bash
# The main job: set-up if needed, then the paper's three validation cases on the full ROS 2 node graph
# (separate processes, lockstep sim time, recorded to MCAP bags), analysis of the bags, a markdown report
# with figures under bags/, and the metrics table on stdout.
#   scripts/demo.sh              all three cases
#   scripts/demo.sh case1        one case (case1 | case2 | arm)
set -euo pipefail
case "${1:-}" in -h|--help)
  cat <<'USAGE'
usage: scripts/demo.sh [case1] [case2] [arm]

The main job: set-up if needed (scripts/setup.sh), then the paper's validation cases on the ROS 2 node
graph (separate processes, lockstep sim time, each run recorded to an MCAP bag that carries its
scenario), the analysis of the bags and a markdown report:
  case1  case1_constrained: constrained planning + C1 (ARC), seed Fig. 5.3   -> bags/case1_constrained/
  case2  case2_disturbance: 1 kN step, C1 (ARC) vs C2 (DRC), Fig. 5.4        -> bags/case2_disturbance/{C1,C2}/
  arm    arm_square: working arm, C1 (lightweight) vs C3 (open loop), 5.5/5.6 -> bags/arm_square/{C1,C3}/
Without arguments all three. Figures and metrics.json go to bags/<scenario>/analysis/, the report to
bags/report.md (scripts/report.py), the metrics and targets to stdout. Exit code non-zero if a run fails.
USAGE
  exit 0;;
esac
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
reports=(); for c in "${cases[@]}"; do reports+=("bags/${scen[$c]}"); done
python scripts/report.py "${reports[@]}" --out bags/report.md --title "ehm demo report"
