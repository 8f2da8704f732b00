#!/usr/bin/env python3
"""Case 1 in real time over CAN against the direct real-time run, through scripts/run.py's runner:
RMS and max of x − x_p of both, their ratio, and the bridge's share of 1 kHz periods with fresh sensor
data (issue 18's targets: ratio <= 1.5, fresh >= 99 %). The bridge and the simulated ECU run under
SCHED_FIFO where permitted (config/scenarios/case1_over_can.yaml).

    scripts/bench_can.py [--runs 3] [--duration 9] [--json out.json]

Timing depends on the machine's load (other SCHED_FIFO processes preempt the bridge and the ECU):
compare runs made side by side, in one session.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from ehm.hardware.bench import compare_runs  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=1, help="pairs of runs (default 1)")
    ap.add_argument("--duration", type=float, help="override the scenario duration [s] (default 9)")
    ap.add_argument("--json", help="write the results to this file")
    a = ap.parse_args(argv)
    rows = []
    print(f"{'run':>4s} {'direct RMS':>11s} {'CAN RMS':>9s} {'ratio':>6s} {'direct max':>11s} {'CAN max':>8s} "
          f"{'fresh':>7s} {'skipped':>8s} {'gap':>7s}  [mm, ms]", flush=True)
    for k in range(a.runs):
        with tempfile.TemporaryDirectory() as d:
            r = compare_runs(d, a.duration)
        rows.append(r)
        dr, cr = r["direct"], r["can"]
        t = cr.get("timing", {}).get("Position_Cylinder", {})
        f = (lambda v, s=1e3: f"{v * s:.4f}" if isinstance(v, float) else "-")
        print(f"{k:4d} {f(dr.get('rms')):>11s} {f(cr.get('rms')):>9s} {f(r.get('rms_ratio'), 1):>6s} "
              f"{f(dr.get('max')):>11s} {f(cr.get('max')):>8s} {f(t.get('fresh'), 100):>7s} "
              f"{f(t.get('skipped'), 100):>8s} {t.get('longest_gap_ms', float('nan')):7.1f}"
              + ("" if dr["ok"] and cr["ok"] else f"  FAILED {dr['died']} {cr['died']}"), flush=True)
    print(f"load average {os.getloadavg()}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
