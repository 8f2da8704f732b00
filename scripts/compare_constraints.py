#!/usr/bin/env python3
"""Run a scenario's variants offline and tabulate how the machine's bounds acted (issue 15).

    scripts/compare_constraints.py [config/scenarios/arm_square_8s.yaml] [--variants C1 C1_uncoupled] [--json out.json]

Per variant: share of the machine's asymmetric velocity bounds reached, bound violations (in force,
machine, pump budget), time with the planned pump demand at the budget and with the plant's pump
saturated, tool-path error (in time and as a path) and cylinder lag. See ehm.analysis.constraints.
"""

from __future__ import annotations

import _venv  # noqa: F401  (re-executes in the workspace venv)

import argparse
import json
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="config/scenarios/arm_square_8s.yaml")
    ap.add_argument("--variants", nargs="*", default=None, help="run names (default: all)")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args = ap.parse_args(argv)
    from ehm.analysis.constraints import constraint_report
    from ehm.config import ConfigError
    from ehm.sim import build
    from ehm.sim.loop import run_scenario
    from ehm.sim.scenario import load_runs

    try:
        runs = load_runs(args.scenario)
    except (ConfigError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    names = args.variants or list(runs)
    unknown = [n for n in names if n not in runs]
    if unknown:
        print(f"error: no variant {unknown} in {args.scenario} (has {list(runs)})", file=sys.stderr)
        return 2
    report = {}
    for name in names:
        sc = runs[name]
        model = build.machine_model(sc)
        rd = run_scenario(sc)
        report[name] = constraint_report(rd, model, sc.planner.pump_flow_max)
    cyl = list(next(iter(report.values()))["cylinders"])
    print(f"{'variant':14s} " + " ".join(f"{c + ' +/-share':>16s}" for c in cyl)
          + f" {'viol':>9s} {'plan@Q s':>8s} {'pumpsat s':>9s} {'path mm':>13s} {'lag mm':>20s}")
    for name, r in report.items():
        shares = " ".join(f"{r['cylinders'][c]['share_of_v_max']:7.3f}/{r['cylinders'][c]['share_of_v_min']:<8.3f}"
                          for c in cyl)
        v = r["violations"]
        p = r["path"]
        lag = "/".join(f"{1e3 * r['cylinders'][c]['lag_xd_minus_x_max']:.1f}" for c in cyl)
        print(f"{name:14s} {shares} {v['in_force']:3d}/{v['machine_velocity']}/{v['pump_budget']:<3d} "
              f"{r['pump']['planned_at_budget_time']:8.2f} {r['pump']['plant_saturated_time']:9.2f} "
              f"{1e3 * p.get('path_error_max', float('nan')):6.1f}/{1e3 * p.get('time_error_max', float('nan')):<6.1f} {lag:>20s}")
    print("share: max ẋ_p/v_max and min ẋ_p/v_min against the machine's section bounds; viol: in force/"
          "machine velocity/pump budget; path: max distance to the path / max error in time")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
