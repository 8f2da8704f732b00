"""Closed-loop tests of ARC (C1) / DRC (C2) / PID against ehm.plant's ValveControlledCylinder at 1 kHz.

Oracles: asymptotic convergence at rest (error keeps shrinking), projection bounds never crossed,
error falling over repeated cycles, recovery from a 1 kN load step with the load estimate converging
to the applied force, and C2's residual error (no adaptation) at least 5× C1's.
"""

import math

import numpy as np
import pytest

from _control_sim import (ARC_SECTION, DT, PLANT, arc_mapping, cycle_reference, make, rms, run_loop,
                          step_force)
from ehm.signals import CylinderMeasurement, Reference


def test_arc_exact_model_converges_asymptotically_at_rest():
    """Exact nominal model, no disturbance: after a C³ move the error shrinks window after window."""
    ref = cycle_reference(x0=0.15, x1=0.35, move=2.2, dwell=10.0)
    r = run_loop(make("arc", arc_mapping(1.0)), ref, duration=4.2)
    e, t = np.abs(r["e"]), r["t"]
    assert rms(r["e"]) < 0.2e-3                      # during the move, 0.2 m/s peak
    windows = [e[(t >= 2.2 + 0.4 * i) & (t < 2.6 + 0.4 * i)].max() for i in range(5)]
    # shrinks window after window down to a floor of a few nm (the law's central-difference derivatives
    # of F_hd carry O(1e-9) relative round-off): below 10 nm the error may stay level
    floor = 1e-8
    assert all(b < a or max(a, b) < floor for a, b in zip(windows, windows[1:])), windows
    assert windows[-1] < 0.1 * windows[0]
    assert not r["saturated"].any()


@pytest.mark.parametrize("scale", [0.7, 1.3])
def test_arc_mismatch_bounds_hold_and_error_falls_over_cycles(scale):
    """±30 % mismatched nominal model: θ̂ inside [θ_min, θ_max] at every tick; cycle RMS falls."""
    mapping = arc_mapping(scale)
    cyl = mapping["cylinders"]["cylinder"]
    lo, hi = np.array(cyl["theta_min"]), np.array(cyl["theta_max"])
    ref = cycle_reference()
    inside = []

    def check(k, out):
        th = out.parameter_estimates[0]
        inside.append(bool(np.all(th >= lo) and np.all(th <= hi)))

    n_cycles = 3
    r = run_loop(make("arc", mapping), ref, duration=n_cycles * ref.period, on_output=check)
    assert all(inside)
    per = int(round(ref.period / DT))
    cyc = [rms(r["e"][i * per:(i + 1) * per]) for i in range(n_cycles)]
    assert cyc[-1] < cyc[0], cyc
    assert cyc[-1] < 0.5e-3
    # DRC with the same mismatched model keeps a larger error (nothing to learn the load error)
    r2 = run_loop(make("drc", mapping), ref, duration=ref.period)
    assert rms(r2["e"]) > cyc[-1]


@pytest.fixture(scope="module")
def case2():
    ref = cycle_reference()
    out = {}
    for kind in ("arc", "drc"):
        out[kind] = run_loop(make(kind, arc_mapping(1.0)), ref, duration=5.0, force=step_force(1000.0, 2.0))
    return out


def test_case2_arc_recovers_and_estimates_load(case2):
    """1 kN step at t = 2 s: C1's error drops below 10 % of its peak within 0.5 s; F̂_dn moves by
    1 kN ± 5 % by t = 3 s (F̂_dn also holds gravity, so the *change* is compared)."""
    r = case2["arc"]
    t, e = r["t"], np.abs(r["e"])
    after = t >= 2.0
    peak = e[after & (t < 2.5)].max()
    i_peak = np.flatnonzero(after & (e == peak))[0]
    below = np.flatnonzero(e[i_peak:] < 0.1 * peak)
    assert below.size and t[i_peak + below[0]] - 2.0 < 0.5
    pre = r["load"][np.searchsorted(t, 1.99)]
    assert pre == pytest.approx(PLANT.constant_load, rel=0.25)   # gravity + motion-dependent bias
    change = r["load"][np.searchsorted(t, 3.0)] - pre
    assert change == pytest.approx(1000.0, rel=0.05)


def test_case2_drc_residual_at_least_5x_arc(case2):
    """C2 (Γ = 0) keeps a residual error after the step: RMS over 3–5 s ≥ 5× C1's."""
    t = case2["arc"]["t"]
    w = t >= 3.0
    e1, e2 = rms(case2["arc"]["e"][w]), rms(case2["drc"]["e"][w])
    assert e2 >= 5.0 * e1, (e1, e2)
    assert np.all(np.isnan(case2["drc"]["load"]) | (case2["drc"]["load"] == case2["drc"]["load"][0]))


def test_nan_measurement_in_the_loop_gives_neutral_and_loop_continues():
    """A NaN burst in the feedback: neutral command (0), ok=False, θ̂ frozen, no exception; then recovery."""
    ctrl = make("arc", arc_mapping(1.0))
    ref = cycle_reference()
    from ehm.plant.cylinder import ValveControlledCylinder
    plant = ValveControlledCylinder(PLANT, seed=0)
    plant.reset(0.15)
    flags, cmds, thetas = [], [], []
    for k in range(1500):
        xr, vr, ar = ref(k * DT)
        meas = plant.measure()
        if 800 <= k < 805:
            meas = CylinderMeasurement(position=[math.nan], velocity=meas.velocity,
                                       head_pressure=meas.head_pressure, rod_pressure=meas.rod_pressure)
        out = ctrl.update(Reference([xr], [vr], [ar]), meas, DT)
        flags.append(out.ok)
        cmds.append(out.command[0])
        thetas.append(ctrl.theta.copy())
        plant.step(out.command, DT)
    assert flags[799] and not any(flags[800:805]) and all(flags[805:])
    assert all(c == 0.0 for c in cmds[800:805])
    assert np.array_equal(thetas[799], thetas[804])
    assert abs(plant.measure().position[0] - ref(1.5)[0]) < 1e-3


def test_pid_closes_the_loop_within_its_clamp():
    """PID (config gains) on the rig: command never beyond ±1 and the error stays below 1 mm.
    (Its RMS versus ARC is a benchmark number, scripts/bench_control.py, not a test claim.)"""
    from ehm.config import CONFIG_DIR, load_yaml
    pid_map = load_yaml(CONFIG_DIR / "control" / "pid.yaml")["pid"]
    ref = cycle_reference()
    rp = run_loop(make("pid", pid_map), ref, duration=ref.period, force=step_force(1000.0, 2.0))
    assert np.all(np.abs(rp["u"]) <= 1.0)
    assert np.abs(rp["e"]).max() < 1e-3


def test_case1_with_planner_in_front_meets_rms_target():
    """Seed Case 1 shape: x_d peaks at 0.23 m/s, planner v_max 0.20 m/s at 100 Hz, ReferencePropagator
    to 1 kHz: C1's RMS(x − x_p) ≤ 0.2 mm and the planned velocity never exceeds its bound."""
    pytest.importorskip("ehm.planning.nonlinear_filter")
    from _control_sim import p2p_desired, run_planned
    r = run_planned(make("arc", arc_mapping(1.0)), p2p_desired, 9.0, 0.05)
    assert np.abs(r["vr"]).max() <= 0.20 + 1e-9
    assert rms(r["e"]) <= 0.2e-3


def test_arm_lightweight_tracks_and_open_loop_drifts():
    """Working arm, flow mode (LS circuit, upstream compensators), one 12 s run like the seed's cycle:
    the lightweight controller keeps RMS(x − x_r) ≤ 1 mm on every cylinder; C3 (no feedback) has
    ≥ 2× its RMS on every cylinder and its largest error grows from the first 2 s to the last 2 s."""
    pytest.importorskip("ehm.plant.arm_plant")
    from _control_sim import run_arm
    lw = run_arm("lightweight", 12.0)
    c3 = run_arm("open_loop", 12.0)
    t = lw["t"]
    rms_lw = np.sqrt(np.mean(lw["e"] ** 2, axis=0))
    rms_c3 = np.sqrt(np.mean(c3["e"] ** 2, axis=0))
    assert np.all(rms_lw <= 1e-3), rms_lw
    assert not lw["saturated"].any()
    # measured at the default kp = 2 (lowered from 7: higher gains limit-cycle the arm's lightly damped
    # hydraulic modes, see config/control/lightweight.yaml): C3/lightweight RMS = 2.5 / 4.8 / 7.2
    # (boom / arm / tilt); the compensated boom section drifts least without feedback
    assert np.all(rms_c3 >= 2.0 * rms_lw), (rms_c3, rms_lw)
    e3 = np.abs(c3["e"])
    assert e3[t >= 10.0].max() > 2.0 * e3[t < 2.0].max()
