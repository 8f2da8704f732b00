"""Shared closed-loop helpers for the control tests and scripts/bench_control.py (not a test module).

A C³-smooth reference (7th-order point-to-point polynomial moves with dwells), the rig plant from
config/machine/single_cylinder.yaml, nominal ARC models derived from the plant's parameters with an
optional ±x % mismatch, and a 1 kHz loop (dt = 1 ms).
"""

from __future__ import annotations

import math

import numpy as np

from ehm.config import CONFIG_DIR, load, load_yaml
from ehm.control import make_controller
from ehm.control.nominal import arc_cylinder_mapping
from ehm.plant.cylinder import CylinderPlantParams, ValveControlledCylinder
from ehm.plant.force_profile import ForceComponent, ForceProfile
from ehm.signals import Reference

DT = 1.0e-3
PLANT = load(CylinderPlantParams, CONFIG_DIR / "machine" / "single_cylinder.yaml", section="plant")
ARC_SECTION = load_yaml(CONFIG_DIR / "control" / "arc.yaml")["arc"]
#: Ω_θ of config/control/arc.yaml in physical terms (the θ bounds there follow from these)
BOUNDS = dict(mass_min=100.0, mass_max=300.0, viscous_max=3000.0, coulomb_max=500.0, load_abs_max=4000.0,
              bulk_modulus_min=3.0e8, bulk_modulus_max=1.5e9, leakage_max=3.0e-12, valve_gain_min=0.5,
              valve_gain_max=1.5)


def poly7(s: float):
    """C³ unit step p(s), p', p'' on s ∈ [0, 1] (zero velocity/acceleration/jerk at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return (35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7,
            140 * s**3 - 420 * s**4 + 420 * s**5 - 140 * s**6,
            420 * s**2 - 1680 * s**3 + 2100 * s**4 - 840 * s**5)


def cycle_reference(x0=0.15, x1=0.35, move=2.2, dwell=0.4):
    """Reference t -> (x_r, ẋ_r, ẍ_r): x0 → x1 → x0 moves of ``move`` s with ``dwell`` s pauses, repeated.
    Peak velocity 35/16·|x1 − x0|/move (0.2 m/s for the defaults)."""
    per = 2.0 * (move + dwell)

    def ref(t):
        tt = t % per
        if tt < move:
            a, b, tau = x0, x1, tt
        elif tt < move + dwell:
            return x1, 0.0, 0.0
        elif tt < 2 * move + dwell:
            a, b, tau = x1, x0, tt - move - dwell
        else:
            return x0, 0.0, 0.0
        p, dp, ddp = poly7(tau / move)
        d = b - a
        return a + d * p, d * dp / move, d * ddp / move**2

    ref.period = per
    return ref


def arc_mapping(scale: float = 1.0, adapt_rates=None) -> dict:
    """The ARC section of config/control/arc.yaml with the cylinder model rebuilt from the *plant's*
    parameters multiplied by ``scale`` (1.3 / 0.7 = ±30 % mismatch); gains from the config."""
    g = PLANT.geometry
    cyl_cfg = ARC_SECTION["cylinders"]["cylinder"]
    rates = cyl_cfg["adaptation_rate"] if adapt_rates is None else adapt_rates
    cyl = arc_cylinder_mapping(
        head_area=g.head_area, rod_area=g.rod_area, stroke=g.stroke, dead_volume_head=PLANT.dead_volume_head,
        dead_volume_rod=PLANT.dead_volume_rod, kq1=PLANT.valve.kq1, kq2=PLANT.valve.kq2,
        supply_pressure=PLANT.valve.supply_pressure, tank_pressure=PLANT.valve.tank_pressure, mass=PLANT.mass,
        viscous_friction=PLANT.viscous_friction, coulomb_friction=PLANT.coulomb_friction,
        load_force=PLANT.constant_load, bulk_modulus=PLANT.bulk_modulus, leakage=PLANT.leakage,
        bounds=BOUNDS, adaptation_rate=rates, scale=scale)
    return {**ARC_SECTION, "cylinders": {"cylinder": cyl}}


def step_force(amplitude=1000.0, t0=2.0) -> ForceProfile:
    """External force step [N] at ``t0`` [s] (positive pushes the rod out)."""
    return ForceProfile(components=(ForceComponent(kind="step", amplitude=amplitude, start_time=t0),))


def run_loop(ctrl, ref, duration, x0=0.15, force=None, on_output=None):
    """Close the loop plant ↔ ``ctrl`` at 1 kHz for ``duration`` s.

    Returns dict of arrays: t, e = x − x_r [m], u (command), load (load-force estimate [N]),
    saturated; ``on_output(k, out)`` is called every tick if given.
    """
    plant = ValveControlledCylinder(PLANT, force_profile=force, seed=0)
    plant.reset(x0)
    ctrl.reset(plant.measure())
    n = int(round(duration / DT))
    t = np.arange(n) * DT
    e, u, load_, sat = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
    for k in range(n):
        xr, vr, ar = ref(t[k])
        meas = plant.measure()
        out = ctrl.update(Reference([xr], [vr], [ar]), meas, DT)
        if on_output is not None:
            on_output(k, out)
        plant.step(out.command, DT)
        e[k] = meas.position[0] - xr
        u[k], load_[k], sat[k] = out.command[0], out.load_force_estimate[0], out.saturated[0]
    return {"t": t, "e": e, "u": u, "load": load_, "saturated": sat}


def rms(a) -> float:
    return float(math.sqrt(np.mean(np.square(a))))


def make(kind, mapping, names=("cylinder",)):
    return make_controller(kind, mapping, list(names))


# ---------------------------------------------------------------------------------------------------
# Seed-case-like runs with the planner in front (20 Hz x_d with first-order hold -> 100 Hz planner ->
# ReferencePropagator -> 1 kHz controller), mirroring config/scenarios/case{1,2}_*.yaml.
def p2p_desired(t, t_start=0.5, a=0.05, b=0.40, v_peak=0.23, dwell=1.0):
    """Case 1 x_d, ẋ_d: a → b → a rest-to-rest C³ moves with peak velocity ``v_peak`` [m/s]."""
    T = 35.0 / 16.0 * abs(b - a) / v_peak
    tt = t - t_start
    if tt < 0:
        return a, 0.0
    for lo, hi in ((a, b), (b, a)):
        if tt < T:
            p, dp, _ = poly7(tt / T)
            return lo + (hi - lo) * p, (hi - lo) * dp / T
        tt -= T
        if tt < dwell:
            return hi, 0.0
        tt -= dwell
    return a, 0.0


def sine_desired(t, offset=0.25, amplitude=0.10, period=4.0, ramp=1.0):
    """Case 2 x_d, ẋ_d: offset + amplitude·r(t)·sin(2πt/period) with a linear ramp r over ``ramp`` s."""
    w = 2.0 * math.pi / period
    r, dr = (t / ramp, 1.0 / ramp) if t < ramp else (1.0, 0.0)
    return offset + amplitude * r * math.sin(w * t), amplitude * (r * w * math.cos(w * t) + dr * math.sin(w * t))


def run_planned(ctrl, desired, duration, x0, force=None, stamp="start", v_max=0.20, a_max=1.0):
    """Closed loop with the NonlinearFilterPlanner (100 Hz) and ReferencePropagator in front.

    stamp="start": the propagator gets (x_p(i), ẋ_p(i), ẍ_p(i)) stamped iT, i.e. the planner state at
    the start of the step with the acceleration it applies over [iT, (i+1)T) — exact between samples.
    stamp="end": it gets the planner's returned sample (x_p(i+1), ẋ_p(i+1), ẍ_p(i)) stamped (i+1)T and
    extrapolates with the previous step's acceleration (for comparison).
    Returns dict t, e = x − x_r [m], load [N], xr, vr.
    """
    from ehm.control import ReferencePropagator
    from ehm.planning.nonlinear_filter import NonlinearFilterPlanner
    from ehm.signals import PlannedSample

    plant = ValveControlledCylinder(PLANT, force_profile=force, seed=0)
    plant.reset(x0)
    ctrl.reset(plant.measure())
    planner = NonlinearFilterPlanner(0.01, [-v_max], [v_max], [-a_max], [a_max])
    planner.reset([x0], [0.0])
    prop = ReferencePropagator(ctrl.names)
    n = int(round(duration / DT))
    out = {k: np.zeros(n) for k in ("e", "load", "xr", "vr")}
    held = None
    for k in range(n):
        t = k * DT
        if k % 50 == 0:                       # 20 Hz command layer
            held = (t, *desired(t))
        if k % 10 == 0:                       # 100 Hz planner, first-order hold of x_d
            ts, xs, vs = held
            p0, v0 = planner.position.copy(), planner.velocity.copy()
            s = planner.step([xs + vs * (t - ts)], [vs])
            if stamp == "start":
                prop.set_sample(PlannedSample(p0, v0, s.acceleration, s.velocity_min, s.velocity_max,
                                              s.acceleration_min, s.acceleration_max), t)
            else:
                prop.set_sample(s, t + 0.01)
        ref = prop.reference(t)
        meas = plant.measure()
        o = ctrl.update(ref, meas, DT)
        plant.step(o.command, DT)
        out["e"][k] = meas.position[0] - ref.position[0]
        out["load"][k] = o.load_force_estimate[0]
        out["xr"][k], out["vr"][k] = ref.position[0], ref.velocity[0]
    out["t"] = np.arange(n) * DT
    return out


# ---------------------------------------------------------------------------------------------------
# Working arm (flow mode, LS circuit with upstream compensators) — ehm.plant.WorkingArmPlant.
def arm_reference(strokes, move=4.0, lo=0.3, hi=0.7, phase=1.0):
    """Per-cylinder C³ moves lo·L ↔ hi·L of ``move`` s, cylinder i shifted by i·phase s."""
    def ref(t):
        cols = []
        for i, L in enumerate(strokes):
            a, b = lo * L, hi * L
            tt = (t + i * phase) % (2 * move)
            if tt >= move:
                a, b, tt = b, a, tt - move
            p, dp, ddp = poly7(tt / move)
            cols.append((a + (b - a) * p, (b - a) * dp / move, (b - a) * ddp / move ** 2))
        return [list(z) for z in zip(*cols)]
    return ref


def run_arm(kind, duration, section=None):
    """Close the loop of a flow-mode controller on the working arm; returns t, e (n×3) [m], saturated."""
    from ehm.plant import LoadSensingParams, WorkingArmDynamics, WorkingArmPlant
    from ehm.plant.arm_dynamics import load_arm

    hyd = load(LoadSensingParams, CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml", section="hydraulics")
    dyn = WorkingArmDynamics(load_arm(CONFIG_DIR / "machine" / "wheel_loader_arm.yaml"))
    names = list(dyn.names)
    section = section or load_yaml(CONFIG_DIR / "control" / f"{kind}.yaml")[kind]
    ctrl = make_controller(kind, section, names)
    ref = arm_reference([c.stroke for c in dyn.cylinders])
    plant = WorkingArmPlant(hyd, dyn)
    plant.reset(ref(0.0)[0])
    n = int(round(duration / DT))
    e, sat = np.zeros((n, len(names))), np.zeros(n, dtype=bool)
    for k in range(n):
        xr, vr, ar = ref(k * DT)
        meas = plant.measure()
        out = ctrl.update(Reference(xr, vr, ar), meas, DT)
        plant.step(out.command, DT)
        e[k] = meas.position - np.asarray(xr)
        sat[k] = bool(out.saturated.any())
    return {"t": np.arange(n) * DT, "e": e, "saturated": sat, "names": names}
