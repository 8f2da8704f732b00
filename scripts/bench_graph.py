#!/usr/bin/env python3
"""Real-time factor (sim time / wall time) of the lockstep graph at 1 kHz control, with recording,
per paper case, side by side in one run: separate processes with the events executor (the default of
scripts/run.py) and with the single-threaded executor, all nodes in one process, and the offline loop
(no ROS); for reference also the separate processes without CPU pinning and without the recorder. scripts/bench_graph.py [--duration 3] [--cases case1 case2 arm]

The wall time of a graph run is measured from "graph ready" (lockstep start) to the run's end, taken from
the actuation node's log, so process start-up is excluded; the start-up is reported separately.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from ehm.runner import GraphRun  # noqa: E402
from ehm.sim.loop import ClosedLoop  # noqa: E402
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping  # noqa: E402

CASES = {"case1": "case1_constrained", "case2": "case2_disturbance", "arm": "arm_square"}
_STAMP = re.compile(r"\[(\d+\.\d+)\]")


def _lockstep_wall(log: Path) -> float:
    t_start = t_end = None
    for line in log.read_text(errors="replace").splitlines():
        m = _STAMP.search(line)
        if m and "graph ready" in line:
            t_start = float(m.group(1))
        if m and "run complete" in line:
            t_end = float(m.group(1))
    return (t_end - t_start) if t_start is not None and t_end is not None else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=3.0, help="sim seconds per run (default 3)")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for c in a.cases:
            data = deep_merge(load_scenario_mapping(ROOT / "config/scenarios" / f"{CASES[c]}.yaml"),
                              {"duration": a.duration})
            name, mapping = next(iter(expand_variants(data).items()))
            t0 = time.perf_counter()
            ClosedLoop(scenario_from_mapping(mapping)).run()
            offline = a.duration / (time.perf_counter() - t0)
            rtf = {}
            for label, kw in (("processes+events", {"executor": "events"}),
                              ("processes+single", {"executor": "single"}),
                              ("unpinned", {"executor": "events", "pin": False}),
                              ("no recorder", {"executor": "events", "record": False})):
                kw = {"record": True, **kw}
                g = GraphRun(name, mapping, Path(tmp) / f"{c}_{label.replace(' ', '_')}", **kw)
                t0 = time.perf_counter()
                res = g.run(show_progress=False)
                total = time.perf_counter() - t0
                wall = _lockstep_wall(g.logs["actuation"])
                rtf[label] = (a.duration / wall if res.ok else float("nan"), total - wall)
            g = GraphRun(name, mapping, Path(tmp) / f"{c}_inproc", record=True, executor="events")
            t0 = time.perf_counter()
            res = g.run_single_process()
            rtf["one process+events"] = (a.duration / (time.perf_counter() - t0) if res.ok else float("nan"), 0.0)
            rows.append((c, offline, rtf))
    print(f"real-time factor (sim s / wall s), {a.duration:g} s of sim time per run, 1 kHz control, recorder on "
          "unless said; the processes are pinned (scripts/run.py's default) unless said")
    print(f"{'case':8s} {'offline loop':>13s} {'processes+events':>17s} {'processes+single':>17s} "
          f"{'one process':>12s} {'start-up [s]':>13s} {'| unpinned':>10s} {'no recorder':>12s}")
    for c, off, rtf in rows:
        print(f"{c:8s} {off:13.2f} {rtf['processes+events'][0]:17.2f} {rtf['processes+single'][0]:17.2f} "
              f"{rtf['one process+events'][0]:12.2f} {rtf['processes+events'][1]:13.1f} "
              f"{rtf['unpinned'][0]:10.2f} {rtf['no recorder'][0]:12.2f}")
    print("target: >= 3x real time for the lockstep graph")
    return 0


if __name__ == "__main__":
    sys.exit(main())
