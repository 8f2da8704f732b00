#!/usr/bin/env python3
"""Issue 21 item 3's targets on the rig as built, offline loop: scripts/uncertainty_targets.py [--payloads].

Prints Case 1 (C1 RMS(x − x_p) ≤ 0.2 mm, max ẋ_p within its bound) and, for Case 2 variants (steps of ±1 to
2 kN at 2–3 s, sine periods 4–8 s, runs of t_step + 3 s), C1's time back under 10 % of its peak (≤ 0.5 s),
the load-estimate change 1 s after the step against the step (within 5 %) and C2/C1 residual RMS (≥ 5×).
With --payloads also the arm square's targets (C1 RMS ≤ 0.5 mm per cylinder, C3/C1 final error ≥ 10×) at
payloads 0, 50, 150 kg. Exit 0 always (a table, not a test: tests/unit/test_control_uncertainty.py and
tests/unit/test_arm_square_targets.py hold what is met).
"""

from __future__ import annotations

import _venv  # noqa: F401  (re-executes in the workspace venv)

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

#: (step amplitude [N], step time [s], sine period [s]) of the Case 2 variants
CASE2_VARIANTS = ((1000.0, 2.0, 8.0), (-1000.0, 2.0, 8.0), (1000.0, 2.0, 4.0), (2000.0, 3.0, 6.0),
                  (-2000.0, 2.5, 4.0), (1500.0, 2.5, 5.0), (-1500.0, 3.0, 7.0))
#: seconds after the step at which the load-estimate change is read (issue 21: 1 s)
LOAD_WINDOW = 1.0


def _run(path, variant=None, patch=None):
    from ehm.sim.loop import run_scenario
    from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping

    runs = expand_variants(load_scenario_mapping(path))
    m = runs[variant] if variant else next(iter(runs.values()))
    return run_scenario(scenario_from_mapping(deep_merge(m, patch or {})))


def load_change(rd, t0: float) -> float:
    """Change of C1's load-force estimate [N] from just before t0 to t0 + LOAD_WINDOW."""
    import numpy as np

    tc, L = rd.t_ctrl, rd.load_force_estimate[:, 0]
    return float(L[min(np.searchsorted(tc, t0 + LOAD_WINDOW), tc.size - 1)] - L[np.searchsorted(tc, t0) - 1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payloads", action="store_true", help="also the arm square at 0 / 50 / 150 kg")
    a = ap.parse_args(argv)
    from ehm.analysis.metrics import cylinder_metrics, disturbance_metrics

    c = cylinder_metrics(_run("config/scenarios/case1_constrained.yaml"))["cylinder"]
    print(f"case 1 C1 as built: RMS(x - x_p) {c['rms_x_minus_xp'] * 1e3:.4f} mm (<= 0.2), "
          f"max xp_dot {c['max_xp_dot']:.4f} m/s (bound {c['v_max_bound']:.2f})")
    print("case 2 as built: step [N], t_step [s], period [s] | recovery to 10 % [s] (<= 0.5) | "
          "load-estimate change error at +1 s [%] (<= 5) | C2/C1 residual (>= 5)")
    for amp, t0, per in CASE2_VARIANTS:
        patch = {"duration": t0 + 3.0, "plant": {"force_profile": [{"kind": "step", "amplitude": amp, "start_time": t0}]},
                 "command": {"profile": {"period": per}}}
        r1 = _run("config/scenarios/case2_disturbance.yaml", "C1", patch)
        r2 = _run("config/scenarios/case2_disturbance.yaml", "C2", patch)
        d1, d2 = disturbance_metrics(r1, t0, amp), disturbance_metrics(r2, t0, amp)
        err = 100.0 * abs(load_change(r1, t0) - amp) / abs(amp)
        print(f"  {amp:+7.0f} {t0:4.1f} {per:4.1f} | {d1['recovery_time_10pct']:.3f} | {err:5.1f} | "
              f"{d2['residual_rms'] / d1['residual_rms']:6.1f}", flush=True)
    if a.payloads:
        from ehm.sim.loop import run_scenario
        from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping
        from ehm.sim.sweep import arm_machine_file

        runs = expand_variants(load_scenario_mapping("config/scenarios/arm_square.yaml"))
        print("arm square: payload [kg] | C1 RMS(x - x_p) boom/arm/tilt [mm] (<= 0.5) | C3/C1 final error (>= 10)")
        for payload in (0.0, 50.0, 150.0):
            res = {}
            for v in ("C1", "C3"):
                m = deep_merge(runs[v], {"plant": {"machine": arm_machine_file(payload, runs[v]["plant"]["machine"])}})
                res[v] = cylinder_metrics(run_scenario(scenario_from_mapping(m)))
            rms = " / ".join(f"{res['C1'][n]['rms_x_minus_xp'] * 1e3:.3f}" for n in res["C1"])
            ratio = " / ".join(f"{res['C3'][n]['final_abs_x_minus_xp'] / res['C1'][n]['final_abs_x_minus_xp']:.0f}"
                               for n in res["C1"])
            print(f"  {payload:5.0f} | {rms} | {ratio}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
