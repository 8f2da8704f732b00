#!/usr/bin/env bash
# One command for one of the paper's validation cases: set-up if needed, the node graph run(s) with
# recording, the analysis (figures + metrics.json under bags/), and the metrics table. Same as
# scripts/demo.sh case2.
case "${1:-}" in -h|--help)
  echo "usage: scripts/case2.sh"
  echo
  echo "Runs case2_disturbance (1 kN step, C1 vs C2, seed Fig. 5.4) on the node graph with"
  echo "recording, analyses the bags and writes the report: the same as scripts/demo.sh case2 (see its --help)."
  exit 0;;
esac
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/demo.sh" case2
