#!/usr/bin/env bash
# One command for one of the paper's validation cases: set-up if needed, the node graph run(s) with
# recording, the analysis (figures + metrics.json under bags/), and the metrics table. Same as
# scripts/demo.sh case1.
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/demo.sh" case1
