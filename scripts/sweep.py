#!/usr/bin/env python3
"""Property sweep of the offline loop: scripts/sweep.py [--n 1000] [--seed 0] [--workers 2] [--out bags/sweep]
[--scheduler ADDRESS | --dask] [--resume].

Draws N random scenarios (ehm.sim.sweep.random_scenario: random case, planner bounds, plant parameters,
±30 % controller mismatch, force profile, setpoints, 2-4 s), runs each in the offline closed loop (no ROS)
in parallel, and checks that every run has 0 planner bound violations, bounds in force inside the
configured ones, the pump-flow budget met, chamber pressures inside [cavitation, relief] and no NaN/inf.
Prints a progress bar (stderr) and a summary table (stdout); writes OUT/summary.json (summary, wall time,
all results; failing scenarios with their full mapping) and OUT/sweep_histograms.png.
Each result is appended to OUT/results.jsonl as it comes; --resume continues a killed sweep from it (the
scenarios it holds are not run again; same final result). --scheduler tcp://HOST:PORT runs the scenarios on
an existing dask.distributed cluster (its workers must import ehm), --dask (= --scheduler local) on a
LocalCluster of --workers processes on loopback; the results equal those of the local run (ehm.sim.sweep_exec).
Exit code 0 if every property held, 1 if any failed, 2 on a usage/config error.
Reproduce one scenario: ehm.sim.sweep.run_one(seed, index).
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from ehm.config import ConfigError, load  # noqa: E402
from ehm.sim.sweep import CASE_KINDS, PROPERTY_KEYS, SweepRanges, summarise  # noqa: E402
from ehm.sim.sweep_exec import LOG_NAME, run_logged  # noqa: E402

#: Width of the progress bar [characters].
BAR_WIDTH = 40


def progress_bar(stream=sys.stderr, already: int = 0):
    """A ``progress(done, total, result)`` callable drawing a one-line bar with ETA and failure count
    (``already``: results resumed from the log, not counted in the rate)."""
    t0 = time.perf_counter()
    failed = [0]

    def progress(done, total, res):
        failed[0] += 0 if res["ok"] else 1
        el = time.perf_counter() - t0
        eta = el / max(done - already, 1) * (total - done)
        fill = int(BAR_WIDTH * done / total)
        stream.write(f"\r[sweep] |{'#' * fill}{'.' * (BAR_WIDTH - fill)}| {done}/{total} "
                     f"{el:6.1f} s elapsed, ETA {eta:6.1f} s, failed {failed[0]}")
        if done == total:
            stream.write("\n")
        stream.flush()

    return progress


def table_lines(summary: dict) -> list[str]:
    """The summary as text: property failure counts, then per case kind the error distributions."""
    lines = [f"scenarios: {summary['n']}, failed: {summary['failed']}", "",
             f"{'property (must be 0)':<26} {'scenarios failing':>17}"]
    for k in PROPERTY_KEYS:
        lines.append(f"{k:<26} {summary['failures'][k]:>17}")
    lines += ["", "worst-cylinder tracking error x - x_p [mm] and pressure extremes / relief [-]",
              f"{'case':<17} {'n':>4} {'fail':>4} | {'RMS med':>8} {'RMS p95':>8} {'RMS max':>8} | "
              f"{'max med':>8} {'max p95':>8} {'max max':>8} | {'Pmin/rel':>8} {'Pmax/rel':>8}"]
    for kind in summary["per_kind"]:
        d = summary["per_kind"].get(kind)
        if d is None:
            continue
        if "rms_error" not in d:
            lines.append(f"{kind:<17} {d['n']:>4} {d['failed']:>4} | (no completed runs)")
            continue
        r, m = d["rms_error"], d["max_error"]
        lines.append(f"{kind:<17} {d['n']:>4} {d['failed']:>4} | {1e3 * r['median']:8.3f} {1e3 * r['p95']:8.3f} "
                     f"{1e3 * r['max']:8.3f} | {1e3 * m['median']:8.3f} {1e3 * m['p95']:8.3f} {1e3 * m['max']:8.3f} | "
                     f"{d['pressure_min_rel']['min']:8.4f} {d['pressure_max_rel']['max']:8.4f}")
    for plant, d in (summary.get("paired") or {}).items():
        ctrls = list(d["controllers"])
        lines += ["", f"paired comparison, {plant}: the same {d['n']} scenarios with every controller, "
                      "worst-cylinder RMS(x - x_p) [mm]",
                  f"{'controller':<12} {'median':>8} {'p95':>8} {'max':>8} {'mean':>8}"]
        for c in ctrls:
            v = d["controllers"][c]
            lines.append(f"{c:<12} {1e3 * v['median']:8.3f} {1e3 * v['p95']:8.3f} {1e3 * v['max']:8.3f} "
                         f"{1e3 * v['mean']:8.3f}")
        lines.append("lower RMS in the same scenario: " + ", ".join(
            f"{k.replace('<', ' < ')} in {100 * v:.0f} %" for k, v in d["lower_rms_share"].items()))
    return lines


def histograms(results: list[dict], path: Path) -> None:
    """Histograms of the tracking errors (log scale) and pressure extremes per case kind -> PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ehm.sim.sweep import flatten

    done = [r for r in flatten(results) if "rms_error_max" in r]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    panels = ((axes[0, 0], "rms_error_max", "worst-cylinder RMS |x − x_p| [m]", True),
              (axes[0, 1], "max_error_max", "worst-cylinder max |x − x_p| [m]", True),
              (axes[1, 0], "pmin_rel", "min chamber pressure / relief [-]", False),
              (axes[1, 1], "pmax_rel", "max chamber pressure / relief [-]", False))
    for ax, key, label, log in panels:
        vals = {}
        for kind in sorted({r["kind"] for r in done}, key=lambda k: (k not in CASE_KINDS, k)):
            rs = [r for r in done if r["kind"] == kind]
            if key == "pmin_rel":
                v = [r["pressure_min"] / r["relief_pressure"] for r in rs]
            elif key == "pmax_rel":
                v = [r["pressure_max"] / r["relief_pressure"] for r in rs]
            else:
                v = [r[key] for r in rs]
            v = [x for x in v if math.isfinite(x) and (x > 0 or not log)]
            if v:
                vals[kind] = v
        if not vals:
            continue
        allv = np.concatenate([np.asarray(v) for v in vals.values()])
        if log:
            bins = np.logspace(np.log10(allv.min()), np.log10(allv.max()) + 1e-9, 40)
            ax.set_xscale("log")
        else:
            bins = np.linspace(min(0.0, allv.min()), max(1.0, allv.max()), 41)
        ax.hist(list(vals.values()), bins=bins, stacked=True, label=list(vals.keys()))
        if key in ("pmin_rel", "pmax_rel"):
            for b in (0.0, 1.0):
                ax.axvline(b, color="k", ls="--", lw=1)
        ax.set_xlabel(label)
        ax.set_ylabel("scenarios")
        ax.legend(fontsize=8)
    fig.suptitle(f"offline-loop property sweep: {len(results)} scenarios")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000, help="number of scenarios (default 1000)")
    ap.add_argument("--seed", type=int, default=0, help="sweep seed (default 0)")
    ap.add_argument("--start", type=int, default=0, help="first scenario index (default 0)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", default="bags/sweep", help="output directory (default bags/sweep)")
    ap.add_argument("--scheduler", metavar="ADDRESS",
                    help="run on the dask.distributed scheduler at ADDRESS (tcp://host:port), or 'local' for a "
                         "LocalCluster of --workers processes")
    ap.add_argument("--dask", action="store_true", help="same as --scheduler local")
    ap.add_argument("--resume", action="store_true",
                    help=f"continue the sweep in OUT/{LOG_NAME} (same seed and ranges): run only what it lacks")
    ap.add_argument("--ranges", help="YAML file with a 'sweep' section overriding SweepRanges")
    ap.add_argument("--print-ranges", action="store_true", help="print the ranges as YAML and exit")
    ap.add_argument("--paired", action="store_true",
                    help="run every scenario with each controller of its plant (ARC, DRC, PID on the rig; "
                         "lightweight, PID, C3 on the arm) and report them side by side")
    a = ap.parse_args(argv)
    try:
        ranges = load(SweepRanges, a.ranges, section="sweep") if a.ranges else SweepRanges()
        if a.paired:
            import dataclasses as _dc

            ranges = _dc.replace(ranges, paired=True)
        if a.print_ranges:
            import dataclasses

            import yaml

            print(yaml.safe_dump({"sweep": {k: list(v) if isinstance(v, tuple) else v
                                            for k, v in dataclasses.asdict(ranges).items()}}, sort_keys=False))
            return 0
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        scheduler = "local" if a.dask and not a.scheduler else a.scheduler
        backend = {"backend": "dask", "scheduler": scheduler} if scheduler else {"backend": "local"}
        log_path = out / LOG_NAME
        already = 0
        if a.resume and log_path.exists():
            from ehm.sim.sweep_exec import ResultLog

            with ResultLog(log_path, a.seed, ranges, resume=True) as log:
                already = sum(1 for i in log.done if a.start <= i < a.start + a.n)
            print(f"[sweep] resuming: {already} of {a.n} scenarios already in {log_path}", file=sys.stderr)
        t0 = time.perf_counter()
        results, _ = run_logged(a.n, a.seed, ranges, log_path=log_path, resume=a.resume, start=a.start,
                                progress=progress_bar(already=already), workers=a.workers, **backend)
        wall = time.perf_counter() - t0
    except (ConnectionError, RuntimeError) as exc:
        print(f"[sweep] error: {exc}", file=sys.stderr)
        return 2
    except (ConfigError, ValueError) as exc:
        print(f"[sweep] error: {exc}", file=sys.stderr)
        return 2
    summary = summarise(results)
    cpu = sum(r["wall_time"] for r in results)
    summary.update({"seed": a.seed, "start": a.start, "workers": a.workers, "wall_time": wall,
                    "backend": scheduler and f"dask ({scheduler})" or "local", "resumed": already,
                    "scenario_time_sum": cpu, "simulated_time": sum(r["duration"] for r in results)})
    lines = table_lines(summary)
    where = f"dask scheduler {scheduler}" if scheduler and scheduler != "local" else \
        f"{a.workers} {'dask LocalCluster ' if scheduler else ''}worker(s)"
    lines += ["", f"wall time {wall:.1f} s on {where}; sum of per-scenario run times {cpu:.1f} s "
                  f"(parallel speed-up {cpu / wall:.2f}x); simulated {summary['simulated_time']:.0f} s "
                  f"({summary['simulated_time'] / wall:.1f}x real time)"]
    if already:
        lines.append(f"{already} scenario(s) resumed from {log_path}: the wall time covers the other {a.n - already}")
    if summary["failed"]:
        lines.append(f"failing (seed {a.seed}) indices: {summary['failed_indices'][:50]}"
                     f"{' ...' if summary['failed'] > 50 else ''}")
    print("\n".join(lines))
    (out / "summary.json").write_text(json.dumps({"summary": summary, "results": results}, indent=1, default=str))
    histograms(results, out / "sweep_histograms.png")
    print(f"[sweep] wrote {out / 'summary.json'} and {out / 'sweep_histograms.png'}")
    return 1 if summary["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
