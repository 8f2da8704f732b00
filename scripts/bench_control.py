#!/usr/bin/env python3
"""Motion-control benchmark: cost per cycle and tracking on the simulated rig.

1. Cost of one ``update`` per controller for 1 and 3 cylinders, in µs and as % of a 1 kHz period
   (target: ARC ≤ 5 %). Inputs are pre-built signal objects, so only the controller is timed.
2. Tracking table on the same C³ reference (0.15 ↔ 0.35 m, 0.2 m/s peak, 2 cycles) and the same plant
   (config/machine/single_cylinder.yaml, dt = 1 ms): RMS and max |x − x_r| of C1 (ARC), C2 (DRC) and PID
   with the exact nominal model, ±30 % mismatched models, and a 1 kN load step at t = 2 s.
   ARC/DRC mismatch: every model number (areas, volumes, kq, m, b, Fc, βe, Ci) × 0.7 or × 1.3.
   PID mismatch: its feed-forward gains × 0.7 or × 1.3 (a uniform area/kq scale cancels in A/kq).
   PID tuning (``--tune-pid`` reruns it): feed-forward identified on the plant (constant ±0.3 command),
   then the (kp, ki) of a grid with the lowest nominal RMS; ARC/DRC use config/control/arc.yaml.

3. Seed Case 1 / Case 2 shapes with the 100 Hz planner and ReferencePropagator in front, and the
   working arm (flow mode) with the lightweight controller vs C3.

Usage: .venv/bin/python scripts/bench_control.py [--quick] [--tune-pid]
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "unit"))

from _control_sim import (DT, PLANT, arc_mapping, cycle_reference, make, p2p_desired, rms,  # noqa: E402
                          run_arm, run_loop, run_planned, sine_desired, step_force)
from ehm.config import CONFIG_DIR, load_yaml  # noqa: E402
from ehm.plant.cylinder import ValveControlledCylinder  # noqa: E402
from ehm.signals import CylinderMeasurement, Reference  # noqa: E402

PERIOD = 1.0e-3  # s, the 1 kHz control period the cost is compared with


def cost_table(n_iter: int):
    arc1 = arc_mapping(1.0)
    cyl = arc1["cylinders"]["cylinder"]
    pid = load_yaml(CONFIG_DIR / "control" / "pid.yaml")["pid"]
    lw = load_yaml(CONFIG_DIR / "control" / "lightweight.yaml")["lightweight"]
    ol = load_yaml(CONFIG_DIR / "control" / "open_loop.yaml")["open_loop"]
    names3 = ["boom", "arm", "tilt"]
    arc3 = {**arc1, "cylinders": {n: cyl for n in names3}}
    pid3 = {**pid, "cylinders": {n: pid["cylinders"]["cylinder"] for n in names3}}
    rows = []
    for kind, m1, m3 in (("arc", arc1, arc3), ("drc", arc1, arc3), ("pid", pid, pid3),
                         ("lightweight", lw, lw), ("open_loop", ol, ol)):
        for names in (["cylinder"] if kind in ("arc", "drc", "pid") else ["boom"], names3):
            n = len(names)
            c = make(kind, m1 if n == 1 else m3, names)
            rng = np.random.default_rng(0)
            refs = [Reference(0.25 + 0.01 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                              rng.standard_normal(n)) for _ in range(64)]
            meas = [CylinderMeasurement(position=0.25 + 0.01 * rng.standard_normal(n),
                                        velocity=0.1 * rng.standard_normal(n),
                                        head_pressure=3e6 + 1e5 * rng.standard_normal(n),
                                        rod_pressure=3.4e6 + 1e5 * rng.standard_normal(n),
                                        supply_pressure=1e7) for _ in range(64)]
            for i in range(200):
                c.update(refs[i % 64], meas[i % 64], DT)
            best = math.inf                      # min over 5 repeats: robust to a loaded machine
            for _ in range(5):
                t0 = time.perf_counter()
                for i in range(n_iter // 5):
                    c.update(refs[i & 63], meas[i & 63], DT)
                best = min(best, (time.perf_counter() - t0) / (n_iter // 5))
            us = best * 1e6
            rows.append((kind, n, us, us * 1e-6 / PERIOD * 100.0))
    return rows


def identify_feedforward():
    out = []
    for u in (0.3, -0.3):
        p = ValveControlledCylinder(PLANT, seed=0)
        p.reset(0.25)
        for _ in range(300):
            p.step([u], DT)
        out.append(abs(u) / abs(p.true_state().velocity))
    return out


def pid_mapping(kp, ki, ffe, ffr, ff_scale=1.0):
    return {"mode": "spool", "cylinders": {"cylinder": dict(
        kp=kp, ki=ki, kd=0.0, feedforward_extend=ffe * ff_scale, feedforward_retract=ffr * ff_scale,
        command_limit=1.0)}}


def tune_pid(ref, duration):
    ffe, ffr = identify_feedforward()
    best = None
    print("\nPID grid (nominal plant, RMS [mm]):")
    for kp, kr in itertools.product([20, 40, 80, 160, 320, 640], [0, 2, 10]):
        try:
            r = run_loop(make("pid", pid_mapping(kp, kp * kr, ffe, ffr)), ref, duration)
            v = rms(r["e"]) if np.all(np.isfinite(r["e"])) else math.inf
        except FloatingPointError:
            v = math.inf
        print(f"  kp {kp:4d}  ki {kp * kr:5d}  RMS {v * 1e3:9.4f}")
        if best is None or v < best[0]:
            best = (v, kp, kp * kr)
    print(f"  -> best kp {best[1]}, ki {best[2]}; feed-forward {ffe:.4f} / {ffr:.4f} s/m")
    return best[1], best[2], ffe, ffr


def tracking_table(ref, duration, pid_gains):
    kp, ki, ffe, ffr = pid_gains
    rows = []
    cases = [("nominal", 1.0, None), ("mismatch -30 %", 0.7, None), ("mismatch +30 %", 1.3, None),
             ("1 kN step @2 s", 1.0, step_force(1000.0, 2.0))]
    for label, scale, force in cases:
        for name, ctrl in (("C1 arc", make("arc", arc_mapping(scale))), ("C2 drc", make("drc", arc_mapping(scale))),
                           ("PID", make("pid", pid_mapping(kp, ki, ffe, ffr, scale)))):
            try:
                r = run_loop(ctrl, ref, duration, force=force)
                e = r["e"]
                w = r["t"] >= (3.0 if force is not None else duration / 2.0)
                rows.append((label, name, rms(e) * 1e3, np.abs(e).max() * 1e3, rms(e[w]) * 1e3,
                             100.0 * r["saturated"].mean()))
            except FloatingPointError:
                rows.append((label, name, math.inf, math.inf, math.inf, math.nan))
    return rows


def seed_cases(pid_gains):
    """Case 1 / Case 2 shapes with the 100 Hz planner and the ReferencePropagator in front."""
    kp, ki, ffe, ffr = pid_gains
    print("\nSeed Case 1 shape (x_d 0.05->0.40->0.05 m, 0.23 m/s peak; planner v_max 0.20, a_max 1.0)")
    print(f"{'ctrl':7s} {'stamp':6s} {'RMS mm':>9s} {'max mm':>9s}")
    for name, kind, mapping in (("C1 arc", "arc", arc_mapping(1.0)), ("C2 drc", "drc", arc_mapping(1.0)),
                                ("PID", "pid", pid_mapping(kp, ki, ffe, ffr))):
        for stamp in ("start", "end") if kind == "arc" else ("start",):
            r = run_planned(make(kind, mapping), p2p_desired, 9.0, 0.05, stamp=stamp)
            print(f"{name:7s} {stamp:6s} {rms(r['e']) * 1e3:9.4f} {np.abs(r['e']).max() * 1e3:9.4f}")
    print("\nSeed Case 2 shape (sine 0.25 ± 0.10 m, 4 s; 1 kN step at t = 2 s; planner in front)")
    res = {}
    for kind in ("arc", "drc"):
        r = run_planned(make(kind, arc_mapping(1.0)), sine_desired, 6.0, 0.25, force=step_force(1000.0, 2.0))
        r0 = run_planned(make(kind, arc_mapping(1.0)), sine_desired, 6.0, 0.25)
        t, e = r["t"], np.abs(r["e"])
        win = (t >= 2.0) & (t < 2.5)
        peak = e[win].max()
        ip = np.flatnonzero(win & (e == peak))[0]
        first = np.flatnonzero(e[ip:] < 0.1 * peak)
        i3, i0 = int(round(3.0 / DT)), int(round(1.99 / DT))
        res[kind] = rms(r["e"][t >= 3.0])
        print(f"  {kind}: peak {peak * 1e3:.3f} mm; first |e| < 10 % peak "
              f"{(t[ip + first[0]] - 2.0) if first.size else float('nan'):.3f} s after the step; "
              f"RMS 3-6 s {res[kind] * 1e3:.4f} mm; load estimate change at 3 s "
              f"{r['load'][i3] - r['load'][i0]:.0f} N (minus the same run without the step: "
              f"{(r['load'][i3] - r['load'][i0]) - (r0['load'][i3] - r0['load'][i0]):.0f} N)")
    print(f"  C2/C1 RMS 3-6 s: {res['drc'] / res['arc']:.2f}")


def arm_table():
    """Working arm (flow mode): lightweight vs C3 on per-cylinder C³ moves (30 % <-> 70 % stroke)."""
    print("\nWorking arm, flow mode (LS circuit), 12 s, per-cylinder 4 s moves 30 % <-> 70 % stroke")
    res = {k: run_arm(k, 12.0) for k in ("lightweight", "open_loop")}
    t = res["lightweight"]["t"]
    names = res["lightweight"]["names"]
    print(f"{'ctrl':12s} " + " ".join(f"{n + ' RMS':>10s} {n + ' last2s':>12s}" for n in names))
    for k, r in res.items():
        e = r["e"]
        cells = [f"{rms(e[:, i]) * 1e3:10.3f} {np.abs(e[t >= 10.0, i]).max() * 1e3:12.3f}" for i in range(len(names))]
        print(f"{k:12s} " + " ".join(cells) + "   [mm]")
    for i, n in enumerate(names):
        a, b = res["lightweight"]["e"][:, i], res["open_loop"]["e"][:, i]
        print(f"  {n}: C3/lightweight RMS {rms(b) / rms(a):6.1f}x, last-2-s max "
              f"{np.abs(b[t >= 10]).max() / np.abs(a[t >= 10]).max():6.1f}x")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer timing iterations")
    ap.add_argument("--tune-pid", action="store_true", help="rerun the PID grid search")
    a = ap.parse_args(argv)
    n_iter = 3000 if a.quick else 20000
    print(f"Controller cost per update (best of 5 means of {n_iter // 5} calls; 1 kHz period = 1000 µs)")
    print(f"{'kind':12s} {'cyl':>3s} {'µs/update':>10s} {'% of 1 ms':>10s}")
    for kind, n, us, pct in cost_table(n_iter):
        print(f"{kind:12s} {n:3d} {us:10.2f} {pct:9.2f}%")
    ref = cycle_reference()
    duration = ref.period * 2
    if a.tune_pid:
        gains = tune_pid(ref, duration)
    else:
        g = load_yaml(CONFIG_DIR / "control" / "pid.yaml")["pid"]["cylinders"]["cylinder"]
        gains = (g["kp"], g["ki"], g["feedforward_extend"], g["feedforward_retract"])
    print(f"\nTracking on the rig, reference 0.15<->0.35 m (0.2 m/s peak), {duration:.1f} s, dt = 1 ms")
    print("late = RMS over the second cycle (t >= 3 s for the load step)")
    print(f"{'case':16s} {'ctrl':7s} {'RMS mm':>9s} {'max mm':>9s} {'late RMS':>9s} {'sat %':>6s}")
    rows = tracking_table(ref, duration, gains)
    for label, name, r_, m_, l_, s_ in rows:
        print(f"{label:16s} {name:7s} {r_:9.4f} {m_:9.4f} {l_:9.4f} {s_:6.1f}")
    by = {(l, n): lr for l, n, _, _, lr, _ in rows}
    for label in ("nominal", "mismatch -30 %", "mismatch +30 %", "1 kN step @2 s"):
        c1, c2, pid = by[(label, "C1 arc")], by[(label, "C2 drc")], by[(label, "PID")]
        print(f"ratio late RMS  {label:16s} C2/C1 {c2 / c1:6.2f}   PID/C1 {pid / c1:6.2f}")
    seed_cases(gains)
    arm_table()


if __name__ == "__main__":
    main()
