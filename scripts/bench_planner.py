#!/usr/bin/env python3
"""Benchmark the nonlinear-filter planner against ruckig (second order, same limits).

Prints two tables:
1. per-cycle wall-clock cost [µs] for 1 and 3 axes, for a 20 Hz set-point staircase fed at 100 Hz and
   for a reference that changes every cycle; ruckig is driven the way an online user would (set the
   target, update(), pass_to_input(), read the new state).  Ratio = ours / ruckig.  "ours" is the
   default backend (the compiled law, ehm/planning/filter_kernel.py); "python" is the Python reference
   law (same bits) through step_values.
2. rest-to-rest arrival steps: ours vs the discrete minimum N_min (symmetric bounds, planner.md §5),
   vs ceil(T*/T) (asymmetric bounds, closed form) and vs ruckig's discretised duration.

Usage: .venv/bin/python scripts/bench_planner.py [--cycles 20000] [--repeats 5] [--cases 30]
ruckig is a benchmark/test dependency only.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import math
import time

import numpy as np

from ehm.planning import NonlinearFilterPlanner

T = 0.01
V, A = 0.2, 1.0


def references(n_axes: int, cycles: int, every: int, rng) -> list[list[float]]:
    if every == 1:
        t = np.arange(cycles) * T
        return [[0.2 * math.sin(0.7 * tk + i) for i in range(n_axes)] for tk in t]
    out, cur = [], [0.0] * n_axes
    for k in range(cycles):
        if k % every == 0:
            cur = [float(x) for x in rng.uniform(-0.3, 0.3, n_axes)]
        out.append(cur)
    return out


def make_ours(n_axes, full_sample, backend="auto"):
    p = NonlinearFilterPlanner(T, -V, V, -A, A, n_axes=n_axes, backend=backend)
    p.reset([0.0] * n_axes)
    f = p.step if full_sample else p.step_values

    def run(refs):
        t0 = time.perf_counter()
        for r in refs:
            f(r)
        return time.perf_counter() - t0
    return run


def make_ruckig(ruckig, n_axes):
    otg = ruckig.Ruckig(n_axes, T)
    inp, out = ruckig.InputParameter(n_axes), ruckig.OutputParameter(n_axes)
    inp.current_position = [0.0] * n_axes
    inp.max_velocity, inp.min_velocity = [V] * n_axes, [-V] * n_axes
    inp.max_acceleration, inp.min_acceleration = [A] * n_axes, [-A] * n_axes

    def run(refs):
        t0 = time.perf_counter()
        for r in refs:
            inp.target_position = r
            otg.update(inp, out)
            out.pass_to_input(inp)
            _ = (out.new_position, out.new_velocity, out.new_acceleration)
        return time.perf_counter() - t0
    return run


def per_cycle(runners, refs, repeats, block=1000):
    """Interleave the runners block by block over the same references; best block mean [µs] each."""
    best = [math.inf] * len(runners)
    for _ in range(repeats):
        for start in range(0, len(refs), block):
            chunk = refs[start:start + block]
            for j, run in enumerate(runners):
                best[j] = min(best[j], run(chunk) / len(chunk))
    return [b * 1e6 for b in best]


def n_min_symmetric(d, v, a, T):
    def dmax(N):
        vb = [min(k * T * a, v, (N - k) * T * a) for k in range(N + 1)]
        return T * sum(0.5 * (vb[k] + vb[k + 1]) for k in range(N))
    N = 1
    while dmax(N) < d * (1.0 - 1e-13):
        N += 1
    return N


def t_star(d, v, a_acc, a_dec):
    if d <= 0.5 * v * v * (1.0 / a_acc + 1.0 / a_dec):
        vp = math.sqrt(2.0 * d * a_acc * a_dec / (a_acc + a_dec))
        return vp * (1.0 / a_acc + 1.0 / a_dec)
    return d / v + 0.5 * v * (1.0 / a_acc + 1.0 / a_dec)


def lp_n_min(d, vmin, vmax, amin, amax, start):
    """Exact discrete-time minimum by linear programming (smallest N with a feasible ZOH input)."""
    from scipy.optimize import linprog

    def feasible(N):
        k = np.arange(N)
        low = np.tril(np.ones((N, N))) * T
        res = linprog(np.zeros(N), A_ub=np.vstack([low, -low]),
                      b_ub=np.concatenate([np.full(N, vmax), np.full(N, -vmin)]),
                      A_eq=np.vstack([T * np.ones(N), T * T * (N - k - 0.5)]), b_eq=[0.0, d],
                      bounds=[(amin, amax)] * N, method="highs")
        return res.status == 0
    N = max(1, start - 3)
    while not feasible(N):
        N += 1
    return N


def arrival_ours(d, vmin, vmax, amin, amax):
    p = NonlinearFilterPlanner(T, vmin, vmax, amin, amax)
    p.reset(0.0)
    for k in range(1, 100000):
        x, v, *_ = p.step_values(d)
        if abs(x[0] - d) <= 1e-9 * max(1.0, abs(d)) and abs(v[0]) <= 1e-9:
            return k
    return None


def arrival_ruckig(ruckig, d, vmin, vmax, amin, amax):
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.max_velocity, inp.min_velocity = [vmax], [vmin]
    inp.max_acceleration, inp.min_acceleration = [amax], [amin]
    inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    traj = ruckig.Trajectory(1)
    ruckig.Ruckig(1, T).calculate(inp, traj)
    return round(traj.duration / T)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cases", type=int, default=30)
    args = ap.parse_args()
    try:
        import ruckig
    except ImportError:  # pragma: no cover
        ruckig = None
        print("ruckig not installed: only our own numbers are printed")
    rng = np.random.default_rng(1)

    print(f"Per-cycle cost [µs] (best 1000-cycle block mean, {args.repeats} x {args.cycles} cycles, interleaved, T = {T} s, "
          f"v = ±{V} m/s, a = ±{A} m/s²)")
    backend = NonlinearFilterPlanner(T, -V, V, -A, A).backend
    print(f"ours = backend {backend!r}; target: 3 axes, ours / ruckig <= 3")
    print(f"{'axes':>4} {'reference':<22} {'ours lists':>10} {'ours Sample':>11} {'python':>8} {'ruckig':>8} "
          f"{'lists/ruckig':>12} {'Sample/ruckig':>13} {'python/ruckig':>13}")
    for n in (1, 3):
        for every, label in ((5, "20 Hz set-points"), (1, "new target each cycle")):
            refs = references(n, args.cycles, every, rng)
            runners = [make_ours(n, False), make_ours(n, True), make_ours(n, False, "python")] + \
                ([make_ruckig(ruckig, n)] if ruckig else [])
            res = per_cycle(runners, refs, args.repeats)
            ours, ours_s, py = res[0], res[1], res[2]
            rk = res[3] if ruckig else float("nan")
            print(f"{n:>4} {label:<22} {ours:>10.2f} {ours_s:>11.2f} {py:>8.2f} {rk:>8.2f} {ours / rk:>12.2f} "
                  f"{ours_s / rk:>13.2f} {py / rk:>13.2f}")

    print()
    print(f"Rest-to-rest arrival [steps] over {args.cases} random cases per row (T = {T} s)")
    print(f"{'bounds':<11} {'ours = ref':>10} {'ours = ref+1':>12} {'ours > ref+1':>12} "
          f"{'ref':<14} {'ours vs ruckig (=, +1, other)':>30} {'ours = LP N_min':>16}")
    for kind in ("symmetric", "asymmetric"):
        hist = {0: 0, 1: 0, "more": 0}
        rk_hist = {0: 0, 1: 0, "other": 0}
        lp_equal = 0
        for _ in range(args.cases):
            if kind == "symmetric":
                v = rng.uniform(0.05, 0.5); a = rng.uniform(0.2, 5.0)
                vmin, vmax, amin, amax = -v, v, -a, a
            else:
                vmin, vmax = -rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.5)
                amin, amax = -rng.uniform(0.2, 5.0), rng.uniform(0.2, 5.0)
            d = rng.uniform(1e-3, 0.8) * rng.choice([-1.0, 1.0])
            k = arrival_ours(d, vmin, vmax, amin, amax)
            if kind == "symmetric":
                ref = n_min_symmetric(abs(d), vmax, amax, T)
            else:
                ts = t_star(d, vmax, amax, -amin) if d > 0 else t_star(-d, -vmin, -amin, amax)
                ref = math.ceil(ts / T - 1e-9)
            diff = k - ref
            hist[diff if diff in (0, 1) else "more"] += 1
            lp_equal += int(k == lp_n_min(d, vmin, vmax, amin, amax, k))
            if ruckig:
                rd = k - arrival_ruckig(ruckig, d, vmin, vmax, amin, amax)
                rk_hist[rd if rd in (0, 1) else "other"] += 1
        ref_name = "N_min" if kind == "symmetric" else "ceil(T*/T)"
        print(f"{kind:<11} {hist[0]:>10} {hist[1]:>12} {hist['more']:>12} {ref_name:<14} "
              f"{rk_hist[0]:>10}, {rk_hist[1]:>3}, {rk_hist['other']:>3} {lp_equal:>13}/{args.cases}")


if __name__ == "__main__":
    main()
