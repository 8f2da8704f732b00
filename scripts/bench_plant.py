#!/usr/bin/env python3
"""Benchmark the plants: real-time factor at the configured substep vs the Radau reference (cost + error).

Usage:  .venv/bin/python scripts/bench_plant.py [--seconds 2.0] [--substeps 1 2 4]

For each plant a 2 s excitation with direction reversals is simulated at 1 kHz (held commands), then the
same right-hand side is integrated by scipy Radau (rtol 1e-9) restarted at every hold interval. Printed
per row: backend (arm: the compiled numba kernel of the configured "auto" and the Python reference model,
which give the same bits), substeps, wall time (best of 3) and real-time factor (simulated / wall seconds) of the fixed-step plant,
wall time of Radau, and the max relative error (‖e‖∞/‖ref‖∞) on positions and pressures.
Targets (lead): >= 100x real time for the cylinder, >= 30x for the arm.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import dataclasses
import math
import time

import numpy as np

import ehm.config as cfg
from ehm.plant import (CylinderPlantParams, ForceProfile, LoadSensingParams, ValveControlledCylinder,
                       WorkingArmDynamics, WorkingArmPlant)
from ehm.plant.arm_dynamics import load_arm
from ehm.plant.integrators import reference_solution

DT = 1e-3


def cylinder_commands(n):
    return [0.6 * math.sin(2 * math.pi * 1.0 * k * DT) + 0.2 * math.sin(2 * math.pi * 3.3 * k * DT) for k in range(n)]


def arm_commands(n_hold, hold):
    out = []
    for k in range(n_hold):
        t = k * hold * DT
        out.append((2.5e-4 * math.sin(2 * math.pi * 0.8 * t), -2.0e-4 * math.sin(2 * math.pi * 1.1 * t),
                    1.5e-4 * math.sin(2 * math.pi * 1.6 * t + 0.5)))
    return out


def bench_cylinder(params, seconds, with_ref=True, repeat=3):
    fp = ForceProfile.from_mapping([{"kind": "sine", "amplitude": 500.0, "frequency": 1.5}])
    plant = ValveControlledCylinder(params, fp)
    n = int(round(seconds / DT))
    u = cylinder_commands(n)
    y0 = plant.state
    wall = math.inf
    for _ in range(repeat):  # best of `repeat` (the machine is shared)
        plant.reset(y0[0])
        out = []
        t0 = time.perf_counter()
        for k in range(n):
            plant.step(np.array([u[k]]), DT)
            out.append(plant.state)
        wall = min(wall, time.perf_counter() - t0)
    if not with_ref:
        return wall, math.nan, math.nan
    t0 = time.perf_counter()
    ref = reference_solution(lambda k: plant.make_rhs(u[k]), y0, DT, n, project=plant.project)
    wall_ref = time.perf_counter() - t0
    a, r = np.array(out), np.array(ref)
    err = max(np.max(np.abs(a[:, i] - r[:, i])) / np.max(np.abs(r[:, i])) for i in (0, 2, 3))
    return wall, wall_ref, err


def bench_arm(hyd, dyn, seconds, with_ref=True, hold=10, repeat=3):
    plant = WorkingArmPlant(hyd, dyn)
    plant.step(np.zeros(plant.n), DT)  # warm-up: loads (or compiles) the numba kernel outside the timing
    plant.reset(plant.true_state().position)
    n_hold = int(round(seconds / (hold * DT)))
    cmds = arm_commands(n_hold, hold)
    y0 = plant.state
    x0 = plant.true_state().position
    wall = math.inf
    for _ in range(repeat):  # best of `repeat` (the machine is shared)
        plant.reset(x0)
        out = []
        t0 = time.perf_counter()
        for k in range(n_hold):
            c = np.array(cmds[k])
            for _ in range(hold):
                plant.step(c, DT)
            out.append(plant.state)
        wall = min(wall, time.perf_counter() - t0)
    if not with_ref:
        return wall, math.nan, math.nan
    spools = [plant.circuit.spool_commands(c) for c in cmds]
    t0 = time.perf_counter()
    ref = reference_solution(lambda k: plant.make_rhs(spools[k]), y0, hold * DT, n_hold, project=plant.project)
    wall_ref = time.perf_counter() - t0
    a, r = np.array(out), np.array(ref)
    nq = plant.n
    xa = np.array([[dyn.kinematics.cylinder_position(i, row[i]) for i in range(nq)] for row in a])
    xr = np.array([[dyn.kinematics.cylinder_position(i, row[i]) for i in range(nq)] for row in r])
    errs = list(np.max(np.abs(xa - xr), axis=0) / np.max(np.abs(xr), axis=0))
    for k in range(nq):
        for j in (2 * nq + 5 * k, 2 * nq + 5 * k + 1):
            errs.append(np.max(np.abs(a[:, j] - r[:, j])) / np.max(np.abs(r[:, j])))
    return wall, wall_ref, max(errs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--substeps", type=int, nargs="*", default=None,
                    help="extra substep counts to compare (the configured one is always shown)")
    args = ap.parse_args()
    cyl = cfg.load(CylinderPlantParams, cfg.CONFIG_DIR / "machine" / "single_cylinder.yaml", section="plant")
    hyd = cfg.load(LoadSensingParams, cfg.CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml", section="hydraulics")
    dyn = WorkingArmDynamics(load_arm(cfg.CONFIG_DIR / "machine" / "wheel_loader_arm.yaml"))
    print(f"excitation {args.seconds:.1f} s at 1 kHz; error = max over positions/pressures of |e|max/|ref|max")
    print(f"{'plant':<15}{'backend':>8}{'substeps':>9}{'wall [s]':>10}{'RTF [x]':>9}{'Radau [s]':>11}{'Radau/plant':>12}"
          f"{'rel. error':>12}{'target':>8}")
    arm_cfg = WorkingArmPlant(hyd, dyn).backend
    rows = [("cylinder", cyl, "python", lambda p: bench_cylinder(p, args.seconds), 100),
            ("arm", hyd, arm_cfg, lambda p: bench_arm(p, dyn, args.seconds), 30)]
    if arm_cfg != "python":
        rows.append(("arm", dataclasses.replace(hyd, backend="python"), "python",
                     lambda p: bench_arm(p, dyn, args.seconds), None))
    for name, base, backend, fn, target in rows:
        counts = [base.substeps] + [s for s in (args.substeps or []) if s != base.substeps]
        for i, ns in enumerate(counts):
            wall, wall_ref, err = fn(dataclasses.replace(base, substeps=ns))
            tag = "" if i else " (cfg)"
            rtf = args.seconds / wall
            verdict = "ref" if target is None else ("ok" if rtf >= target else "MISS")
            print(f"{name + tag:<15}{backend:>8}{ns:>9d}{wall:>10.3f}{rtf:>9.1f}{wall_ref:>11.2f}"
                  f"{wall_ref / wall:>12.1f}{err:>12.2e}{verdict:>8}")


if __name__ == "__main__":
    main()
