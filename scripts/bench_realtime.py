#!/usr/bin/env python3
"""Real time on the wall clock: case 1, case 2 (C1) and the arm square (C1) on the separate-process graph
in real-time mode with the recorder on, with and without the real-time profile (config/realtime.yaml),
side by side in one run, next to the lockstep result of the same scenario and duration.

    scripts/bench_realtime.py [--duration 60] [--cases case1 case2 arm] [--variants rt rt-plain rt-composed]

Per run (ehm.realtime.periods defines the terms; the first 0.1 s, the controller's start-up, is left out):
- fresh+on time: share of 1 ms periods stepped on time (lateness < 1 period) with a command computed from
  a state at most one period old;
- lateness p50 / p99 / p99.9 / max [ms] of the periods' steps;
- state → command latency p50 / p99 / p99.9 [ms]: arrival of the command at the actuation node − the stamp
  of the state it was computed from;
- neutral ticks while the plan moves (the controller's neutral valve command: stale plan or missing
  input; counted from the bag's /ehm/controller_state where the plan's |ẋ_p| > 1 mm/s), stale-plan log
  lines, periods stepped without any command, periods skipped (more than 5 behind);
- tracking RMS(x − x_p) [mm] per cylinder, and its ratio to the lockstep run (the offline loop, which the
  lockstep graph reproduces bit for bit).
- CPU % of the actuation, controller, planner, command and recorder processes (user + system time from
  /proc over the run from sim time 1 s; 100 = one CPU): where the 1 kHz chain's time goes.

Variants: ``rt`` = the default real-time path (separate processes, real-time profile on: SCHED_FIFO,
mlockall, gc freeze, pinning where permitted); ``rt-plain`` = the same without the profile; ``rt-composed``
= ``rt`` with the controller and the actuation node composed in one process on one executor
(``scripts/run.py --compose controller,actuation``; the CPU column then shows that process under both). Without the
profile the numbers measure the machine's other load as much as the graph. Any --duration > 0 is taken
(60 s is the issue's; shorter runs for a quick look).
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from ehm.analysis.bagdata import load_run  # noqa: E402
from ehm.analysis.metrics import run_metrics  # noqa: E402
from ehm.realtime.periods import load_stats  # noqa: E402
from ehm.runner import GraphRun  # noqa: E402
from ehm.sim.loop import ClosedLoop  # noqa: E402
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping  # noqa: E402

CASES = {"case1": ("case1_constrained", None), "case2": ("case2_disturbance", "C1"), "arm": ("arm_square", "C1")}
VARIANTS = {"rt": {"rt_profile": True}, "rt-plain": {"rt_profile": False},
            "rt-composed": {"rt_profile": True, "compose": ("controller", "actuation")}}
#: Leave out the controller's start-up (first plan, first command) [s].
SKIP_START = 0.1
#: |ẋ_p| above which the plan counts as moving [m/s].
MOVING = 1e-3
#: Processes whose CPU share is reported (the 1 kHz chain first), and the sim time [s] from which it counts
#: (after every node's set-up).
CPU_NODES = ("actuation", "controller", "planner", "command", "recorder")
CPU_FROM = 1.0


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time [s] of process ``pid`` so far (/proc/<pid>/stat), None if it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuShare:
    """Runner hook: each node process's CPU share [CPUs] between sim time CPU_FROM and the last poll."""

    def __init__(self):
        self.first = None
        self.last = None

    def sample(self, run):
        return time.monotonic(), {n: cpu_seconds(p.pid) for n, p in run.procs.items() if n in CPU_NODES}

    def __call__(self, run, sim_time):
        if sim_time is None or sim_time < CPU_FROM:
            return
        snap = self.sample(run)
        if self.first is None:
            self.first = snap
        else:
            self.last = snap

    def shares(self) -> dict:
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return {}
        dt = self.last[0] - self.first[0]
        (_, a), (_, b) = self.first, self.last
        return {n: (b[n] - a[n]) / dt for n in CPU_NODES
                if a.get(n) is not None and b.get(n) is not None}


def mapping_of(case: str, duration: float, mode: str) -> dict:
    scen, variant = CASES[case]
    data = deep_merge(load_scenario_mapping(ROOT / "config" / "scenarios" / f"{scen}.yaml"),
                      {"duration": duration, "mode": mode})
    runs = expand_variants(data)
    return runs[variant] if variant else next(iter(runs.values()))


def neutral_while_moving(rd) -> tuple[int, int]:
    """(neutral ticks while the plan moves, neutral ticks after the first plan) from a run's bag."""
    if not rd.t_ctrl.size or not rd.t_plan.size:
        return 0, 0
    neutral = np.any(np.isnan(rd.ref_x), axis=1)
    after = rd.t_ctrl >= rd.t_plan[0]
    speed = np.max(np.abs(np.array([np.interp(rd.t_ctrl, rd.t_plan, rd.vp[:, i]) for i in range(rd.vp.shape[1])])),
                   axis=0)
    return int(np.sum(neutral & after & (speed > MOVING))), int(np.sum(neutral & after))


def rms_mm(rd) -> list[float]:
    m = run_metrics(rd)["cylinders"]
    return [1e3 * m[n]["rms_x_minus_xp"] for n in rd.names]


def lockstep_rms(case: str, duration: float) -> list[float]:
    rd = ClosedLoop(scenario_from_mapping(mapping_of(case, duration, "sim"))).run()
    return rms_mm(rd)


def realtime_run(case: str, variant: str, duration: float, out: Path, domain: int) -> dict:
    mapping = mapping_of(case, duration, "realtime")
    g = GraphRun(f"{case}-{variant}", mapping, out, record=True, executor="events", domain_id=domain,
                 **VARIANTS[variant])
    t0 = time.monotonic()
    cpu = CpuShare()
    res = g.run(timeout=duration * 3 + 120, show_progress=False, hook=cpu)
    if not res.ok:
        return {"error": f"run failed: {res.died}"}
    stats = load_stats(out / "periods.npz", skip_first=int(SKIP_START * mapping["rates"]["control"]))
    rd = load_run(out / "bag")
    moving, after = neutral_while_moving(rd)
    stale_lines = sum(line.count("plan stale") for f in (out / "logs").glob("*.log")
                      for line in f.read_text(errors="replace").splitlines())
    return {"stats": stats, "neutral_moving": moving, "neutral": after, "stale_lines": stale_lines,
            "rms": rms_mm(rd), "wall": time.monotonic() - t0, "cpu": cpu.shares()}


def cpu_text(shares: dict) -> str:
    return "/".join(f"{100 * shares[n]:.0f}" if n in shares else "-" for n in CPU_NODES)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds per run (default 60)")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--variants", nargs="+", default=["rt", "rt-plain", "rt-composed"],
                    choices=list(VARIANTS))
    ap.add_argument("--domain-id", type=int, default=100 + os.getpid() % 100,
                    help="ROS_DOMAIN_ID of the runs (default: one of 100..199 from the pid, not the shared 42)")
    ap.add_argument("--keep", help="keep the runs (bags, logs, period records) under this directory")
    a = ap.parse_args(argv)
    if not a.duration > 0:
        ap.error("--duration must be > 0 s")
    load0 = os.getloadavg()
    print(f"real time, {a.duration:g} s per run, recorder on; load average {load0[0]:.2f} / {load0[1]:.2f} at start",
          flush=True)
    head = (f"{'case':6} {'variant':11} | {'fresh+on time %':>15} | {'lateness p50/p99/p99.9/max ms':>30} | "
            f"{'state->cmd p50/p99/p99.9 ms':>28} | {'neutral moving/all':>18} {'stale log':>9} "
            f"{'no cmd':>6} {'skip':>5} | {'RMS mm RT':>20} {'lockstep':>20} {'RT/LS':>6} | "
            f"{'CPU % act/ctl/plan/cmd/rec':>27}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(a.keep) if a.keep else Path(tmp)
        for case in a.cases:
            ls = lockstep_rms(case, a.duration)
            for variant in a.variants:
                r = realtime_run(case, variant, a.duration, base / case / variant, a.domain_id)
                if "error" in r:
                    rows.append(f"{case:6} {variant:11} | {r['error']}")
                    print(rows[-1], flush=True)
                    continue
                s = r["stats"]
                ratio = max(rt / l if l > 0 else math.inf for rt, l in zip(r["rms"], ls))
                lat = "/".join(f"{v:.2f}" for v in s.lateness_ms)
                lag = "/".join(f"{v:.2f}" for v in s.latency_ms)
                fmt = lambda v: "/".join(f"{x:.3g}" for x in v)  # noqa: E731
                rows.append(f"{case:6} {variant:11} | {100 * s.fresh_on_time:15.2f} | {lat:>30} | {lag:>28} | "
                            f"{r['neutral_moving']:>8}/{r['neutral']:<9} {r['stale_lines']:>9} {s.no_command:>6} "
                            f"{s.skipped:>5} | {fmt(r['rms']):>20} {fmt(ls):>20} {ratio:6.2f} | "
                            f"{cpu_text(r['cpu']):>27}")
                print(rows[-1], flush=True)
    load1 = os.getloadavg()
    print()
    print(head)
    print("-" * len(head))
    for row in rows:
        print(row)
    print(f"load average {load0[0]:.2f} at start, {load1[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
