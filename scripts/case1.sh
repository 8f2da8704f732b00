#!/usr/bin/env bash
# One command for one of the paper's validation cases: set-up if needed, the node graph run(s) with
# recording, the analysis (figures + metrics.json under bags/), and the metrics table. Same as
# scripts/demo.sh case1.
case "${1:-}" in -h|--help)
  echo "usage: scripts/case1.sh"
  echo
  echo "Runs case1_constrained (constrained planning + C1, seed Fig. 5.3) on the node graph with"
  echo "recording, analyses the bags and writes the report: the same as scripts/demo.sh case1 (see its --help)."
  exit 0;;
esac
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/demo.sh" case1
