#!/usr/bin/env python3
"""Benchmark the third-order (jerk-limited) planner against ruckig's third order (same limits).

Prints
1. the per-cycle wall-clock cost [µs] for 1 and 3 axes, for a 20 Hz set-point staircase fed at 100 Hz
   and for a reference that changes every cycle; ruckig driven as an online user would (set the target,
   update(), pass_to_input(), read the new state). Ratio = ours / ruckig (issue 15 target: ≤ 3). "ours"
   is the compiled law through step_values, "step" the full PlannedSample path, "python" the Python law.
2. rest-to-rest arrival: steps after ruckig's time-optimal duration (random bounds, symmetric jerk).

Usage: scripts/bench_jerk_planner.py [--cycles 20000] [--repeats 5] [--cases 200]
Run it at low priority on a shared machine (nice -n 10); it needs no real-time scheduling.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402

import argparse
import math
import time

import numpy as np

from ehm.planning.jerk_filter import JerkFilterPlanner

T = 0.01
V, A, J = 0.2, 1.0, 5.0


def references(n_axes, cycles, every, rng):
    if every == 1:
        t = np.arange(cycles) * T
        return [tuple(0.2 * math.sin(0.7 * tk + i) for i in range(n_axes)) for tk in t]
    out, cur = [], (0.0,) * n_axes
    for k in range(cycles):
        if k % every == 0:
            cur = tuple(float(x) for x in rng.uniform(-0.3, 0.3, n_axes))
        out.append(cur)
    return out


def make_ours(n_axes, mode):
    p = JerkFilterPlanner(T, -V, V, -A, A, -J, J, n_axes=n_axes, backend="python" if mode == "python" else "numba")
    p.reset([0.0] * n_axes)
    f = p.step if mode == "step" else p.step_values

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
    inp.max_jerk = [J] * n_axes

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
    best = [math.inf] * len(runners)
    for _ in range(repeats):
        for start in range(0, len(refs), block):
            chunk = refs[start:start + block]
            for j, run in enumerate(runners):
                best[j] = min(best[j], run(chunk) / len(chunk))
    return [b * 1e6 for b in best]


def arrival_after_ruckig(ruckig, rng, cases):
    out = []
    for _ in range(cases):
        vmax, vn = rng.uniform(0.02, 0.3, 2)
        amax, an = rng.uniform(0.1, 3.0, 2)
        jm = rng.uniform(0.5, 50.0)
        d = float(rng.choice([-1, 1]) * 10 ** rng.uniform(-5, 0))
        r = ruckig.Ruckig(1, T)
        inp, o = ruckig.InputParameter(1), ruckig.OutputParameter(1)
        inp.current_position, inp.target_position = [0.0], [d]
        inp.max_velocity, inp.min_velocity = [vmax], [-vn]
        inp.max_acceleration, inp.min_acceleration = [amax], [-an]
        inp.max_jerk = [jm]
        r.update(inp, o)
        tr = o.trajectory.duration
        p = JerkFilterPlanner(T, -vn, vmax, -an, amax, -jm, jm, backend="numba")
        n = int(tr / T) + 200
        xs = np.array([p.step_values(d)[0][0] for _ in range(n)])
        away = np.nonzero(np.abs(xs - d) > 1e-9 * abs(d))[0]
        out.append((int(away[-1]) + 2 if away.size else 1) - tr / T)
    return np.array(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cases", type=int, default=200)
    args = ap.parse_args()
    import ruckig

    rng = np.random.default_rng(0)
    print(f"per-cycle cost [µs], T = {T} s, |v| ≤ {V}, |a| ≤ {A}, |j| ≤ {J}")
    print(f"{'axes':>4s} {'reference':>10s} {'ours':>7s} {'step':>7s} {'python':>7s} {'ruckig':>7s} {'ratio':>6s}")
    for n in (1, 3):
        for every, label in ((5, "20 Hz sp"), (1, "every"),):
            refs = references(n, args.cycles, every, rng)
            ours, step, ruck = per_cycle([make_ours(n, "numba"), make_ours(n, "step"), make_ruckig(ruckig, n)],
                                         refs, args.repeats)
            py, = per_cycle([make_ours(n, "python")], refs[:2000], 1)
            print(f"{n:4d} {label:>10s} {ours:7.2f} {step:7.2f} {py:7.1f} {ruck:7.2f} {ours / ruck:6.2f}")
    d = arrival_after_ruckig(ruckig, rng, args.cases)
    print(f"rest-to-rest arrival, {args.cases} random cases: steps after ruckig's duration: median "
          f"{np.median(d):.1f}, 90 % {np.percentile(d, 90):.1f}, max {d.max():.1f}, min {d.min():.2f}")


if __name__ == "__main__":
    main()
