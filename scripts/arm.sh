#!/usr/bin/env bash
# One command for one of the paper's validation cases: set-up if needed, the node graph run(s) with
# recording, the analysis (figures + metrics.json under bags/), and the metrics table. Same as
# scripts/demo.sh arm.
case "${1:-}" in -h|--help)
  echo "usage: scripts/arm.sh"
  echo
  echo "Runs arm_square (working arm, C1 vs C3, seed Figs. 5.5 and 5.6) on the node graph with"
  echo "recording, analyses the bags and writes the report: the same as scripts/demo.sh arm (see its --help)."
  exit 0;;
esac
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/demo.sh" arm
