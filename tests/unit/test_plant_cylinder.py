"""ValveControlledCylinder: accuracy vs Radau, statics, bounds, end stops, determinism, bad input."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import brentq

import ehm.config as cfg
from ehm.plant import (CylinderPlantParams, ForceComponent, ForceProfile, ValveControlledCylinder)
from ehm.plant.integrators import reference_solution
from ehm.plant.valve import effective_opening, signed_sqrt

CONFIG = cfg.CONFIG_DIR / "machine" / "single_cylinder.yaml"
DT = 1e-3


@pytest.fixture(scope="module")
def params():
    return cfg.load(CylinderPlantParams, CONFIG, section="plant")


def hydraulic_force(plant):
    s = plant.true_state()
    g = plant.params.geometry
    return g.head_area * s.head_pressure - g.rod_area * s.rod_pressure


def run(plant, u, seconds):
    for _ in range(int(round(seconds / DT))):
        plant.step(np.array([u]), DT)


# ---------------------------------------------------------------------------- valve helpers
@given(st.floats(-1e8, 1e8), st.floats(1e2, 1e6))
@settings(deadline=None, max_examples=200)
def test_signed_sqrt_is_odd_monotone_and_tends_to_sqrt(dp, delta):
    r = signed_sqrt(dp, delta)
    assert signed_sqrt(-dp, delta) == -r
    assert abs(r) <= math.sqrt(abs(dp)) + 1e-12
    assert signed_sqrt(dp + 1.0, delta) >= r
    if abs(dp) > 100 * delta:
        assert r == pytest.approx(math.copysign(math.sqrt(abs(dp)), dp), rel=1e-3)


def test_effective_opening_deadband():
    assert effective_opening(0.05, 0.1) == 0.0
    assert effective_opening(1.0, 0.1) == pytest.approx(1.0)
    assert effective_opening(-0.55, 0.1) == pytest.approx(-0.5)
    assert effective_opening(0.3, 0.0) == 0.3


# ---------------------------------------------------------------------------- accuracy
def test_matches_radau_reference_over_2s_with_reversals(params):
    """Fixed-step RK4 at the configured substep vs solve_ivp Radau (rtol 1e-9) on the SAME rhs."""
    fp = ForceProfile.from_mapping([{"kind": "sine", "amplitude": 500.0, "frequency": 1.5}])
    plant = ValveControlledCylinder(params, fp)
    n = 2000
    u = [0.6 * math.sin(2 * math.pi * 1.0 * k * DT) + 0.2 * math.sin(2 * math.pi * 3.3 * k * DT) for k in range(n)]
    y0 = plant.state
    fixed = []
    for k in range(n):
        plant.step(np.array([u[k]]), DT)
        fixed.append(plant.state)
    ref = np.array(reference_solution(lambda k: plant.make_rhs(u[k]), y0, DT, n, project=plant.project))
    fixed = np.array(fixed)
    v = fixed[:, 1]
    assert np.any(v > 0.05) and np.any(v < -0.05), "excitation must include direction reversals"
    for i in (0, 2, 3):  # x, P1, P2
        err = np.max(np.abs(fixed[:, i] - ref[:, i])) / np.max(np.abs(ref[:, i]))
        assert err < 1e-4, (i, err)


# ---------------------------------------------------------------------------- statics
def test_reset_is_static_equilibrium(params):
    plant = ValveControlledCylinder(params)
    plant.reset(0.2)
    assert hydraulic_force(plant) == pytest.approx(-params.constant_load, rel=1e-12)
    run(plant, 0.0, 0.5)
    assert abs(plant.true_state().position - 0.2) < 1e-9


@given(mass_load=st.floats(-3000.0, 3000.0), pulse=st.floats(-0.4, 0.4), x0=st.floats(0.1, 0.4))
@settings(deadline=None, max_examples=12)
def test_static_holding_after_a_disturbing_pulse(params, mass_load, pulse, x0):
    """After a spool pulse the mass comes to rest and A1·P1 − A2·P2 balances the load to 0.1 %.

    Leakage is switched off: with Ci > 0 and a closed valve the rod creeps while P1 and P2 equalise
    (checked separately below)."""
    p = dataclasses.replace(params, constant_load=mass_load - 1000.0, leakage=0.0)  # load never zero
    plant = ValveControlledCylinder(p)
    plant.reset(x0)
    run(plant, pulse, 0.05)
    run(plant, 0.0, 3.0)
    s = plant.true_state()
    assert abs(s.velocity) < 1e-4
    assert abs(hydraulic_force(plant) + p.constant_load) <= 1e-3 * abs(p.constant_load)


def test_leakage_creep_is_quasi_static(params):
    """With leakage and a closed valve the rod creeps; the force balance then includes the friction."""
    p = dataclasses.replace(params, leakage=1e-11)
    plant = ValveControlledCylinder(p)
    plant.set_state((0.25, 0.0, 6.0e6, 6.0e6 * p.geometry.head_area / p.geometry.rod_area
                     + p.constant_load / p.geometry.rod_area, 0.0, 0.0))
    run(plant, 0.0, 1.0)
    s = plant.true_state()
    assert s.velocity > 1e-4  # P2 > P1: leakage into the head side pushes the rod out
    friction = p.viscous_friction * s.velocity + p.coulomb_friction * math.tanh(s.velocity / p.coulomb_velocity)
    assert abs(hydraulic_force(plant) + p.constant_load - friction) < 1e-3 * abs(p.constant_load)
    g = p.geometry
    # continuity at (nearly) constant force, A1·Ṗ1 = A2·Ṗ2, gives the creep velocity
    q_in = p.leakage * (s.rod_pressure - s.head_pressure)
    V1 = p.dead_volume_head + g.head_area * s.position
    V2 = p.dead_volume_rod + g.rod_area * (g.stroke - s.position)
    A1, A2 = g.head_area, g.rod_area
    v_qs = q_in * (A1 / V1 + A2 / V2) / (A1 ** 2 / V1 + A2 ** 2 / V2)
    assert s.velocity == pytest.approx(v_qs, rel=0.02)


def test_steady_velocity_matches_flow_balance(params):
    """Constant spool opening -> steady velocity from Q1 = A1·v, Q2 = A2·v and the force balance."""
    p = dataclasses.replace(params, leakage=0.0)
    plant = ValveControlledCylinder(p)
    plant.reset(0.05)
    u = 0.4
    run(plant, u, 0.4)
    g, v = p.geometry, p.valve
    A1, A2 = g.head_area, g.rod_area

    def residual(vel):
        p1 = v.supply_pressure - (A1 * vel / (v.kq1 * u)) ** 2
        p2 = v.tank_pressure + (A2 * vel / (v.kq2 * u)) ** 2
        return A1 * p1 - A2 * p2 - p.viscous_friction * vel - p.coulomb_friction * math.tanh(vel / p.coulomb_velocity) \
            + p.constant_load

    v_expected = brentq(residual, 1e-6, 2.0)
    assert plant.true_state().velocity == pytest.approx(v_expected, rel=5e-3)


# ---------------------------------------------------------------------------- bounds
@given(st.lists(st.tuples(st.floats(-1.5, 1.5), st.integers(1, 150)), min_size=3, max_size=25),
       st.floats(-20000.0, 20000.0))
@settings(deadline=None, max_examples=30)
def test_pressures_never_leave_bounds(params, sequence, load):
    plant = ValveControlledCylinder(params, ForceProfile.step(load, 0.1))
    lo, hi = params.pressure_limits.cavitation_pressure, params.pressure_limits.relief_pressure
    for u, n in sequence:
        for _ in range(n):
            plant.step(np.array([u]), DT)
            s = plant.true_state()
            assert lo <= s.head_pressure <= hi and lo <= s.rod_pressure <= hi
            assert -0.01 <= s.position <= params.geometry.stroke + 0.01


def test_relief_valve_limits_an_overrunning_load(params):
    """A 48 kN push-in force on a closed valve needs more than the cracking pressure: the relief opens,
    P1 settles between cracking and relief pressure, the rod sinks at v = −(Q_relief + Q_leak)/A1 and the rod side
    (no inflow) sits at the cavitation floor."""
    load = ForceProfile.from_mapping([{"kind": "ramp", "amplitude": -48000.0, "start_time": 0.01, "duration": 0.2}])
    plant = ValveControlledCylinder(params, load)
    plant.reset(0.45)
    run(plant, 0.0, 0.5)
    s = plant.true_state()
    pl = params.pressure_limits
    p_crack = pl.relief_pressure - pl.relief_override
    assert p_crack < s.head_pressure <= pl.relief_pressure
    assert s.rod_pressure == pl.cavitation_pressure
    q_out = pl.relief_gain * (s.head_pressure - p_crack) + params.leakage * (s.head_pressure - s.rod_pressure)
    assert s.velocity == pytest.approx(-q_out / params.geometry.head_area, rel=0.01)


# ---------------------------------------------------------------------------- end stops
@pytest.mark.parametrize("u", [1.0, -1.0])
def test_end_stop_holds_the_rod_and_balances_the_force(params, u):
    plant = ValveControlledCylinder(params)
    plant.reset(0.25)
    run(plant, u, 3.0)
    s = plant.true_state()
    L, k = params.geometry.stroke, params.end_stops.stiffness
    pen = s.position - L if u > 0 else s.position
    assert abs(pen) < 1e-3 and abs(s.velocity) < 1e-4
    # static balance: hydraulic + load + stop spring force = 0
    f_net = hydraulic_force(plant) + params.constant_load - k * pen
    assert abs(f_net) < 1e-3 * abs(k * pen)
    # stalled against the stop: the pressurised chamber approaches supply
    p_high = s.head_pressure if u > 0 else s.rod_pressure
    assert p_high == pytest.approx(params.valve.supply_pressure, rel=0.02)


# ---------------------------------------------------------------------------- non-idealities
def test_overlap_deadband_blocks_small_commands(params):
    p = dataclasses.replace(params, valve=dataclasses.replace(params.valve, overlap=0.1))
    plant = ValveControlledCylinder(p)
    plant.reset(0.25)
    run(plant, 0.08, 1.0)
    assert abs(plant.true_state().position - 0.25) < 1e-6
    run(plant, 0.5, 0.2)
    assert plant.true_state().position > 0.26


def test_spool_dynamics_disabled_follows_saturated_command(params):
    spool = dataclasses.replace(params.valve.spool, enabled=False, saturation=0.5)
    p = dataclasses.replace(params, valve=dataclasses.replace(params.valve, spool=spool))
    plant = ValveControlledCylinder(p)
    plant.step(np.array([0.9]), DT)
    assert plant.true_state().spool_position == 0.5  # saturated command
    q1, _ = plant.flows()
    q1_half, _ = plant.flows(u=0.5)
    assert q1 == q1_half  # metering uses the saturated value


def test_second_order_spool_step_response(params):
    plant = ValveControlledCylinder(params)
    plant.reset(0.1)
    sp = params.valve.spool
    run(plant, 0.2, 0.002)
    # early response of ẍv = ω²(u − xv) ... ≈ ω² u t²/2 for small t
    expected = sp.natural_frequency ** 2 * 0.2 * 0.002 ** 2 / 2
    assert plant.true_state().spool_position == pytest.approx(expected, rel=0.15)
    run(plant, 0.2, 0.2)
    assert plant.true_state().spool_position == pytest.approx(0.2, rel=1e-3)


def test_sensor_noise_and_quantisation(params):
    sens = dataclasses.replace(params.sensors, position_noise=1e-4, pressure_noise=2e4,
                               position_quantisation=1e-5, pressure_quantisation=1e3)
    p = dataclasses.replace(params, sensors=sens)
    plant = ValveControlledCylinder(p, seed=3)
    xs, ps = [], []
    for _ in range(2000):
        m = plant.measure()
        xs.append(m.position[0])
        ps.append(m.head_pressure[0])
    xs, ps = np.array(xs), np.array(ps)
    truth = plant.true_state()
    assert np.std(xs) == pytest.approx(1e-4, rel=0.1)
    assert np.mean(xs) == pytest.approx(truth.position, abs=1e-5)
    assert np.std(ps) == pytest.approx(2e4, rel=0.1)
    assert np.allclose(xs / 1e-5, np.round(xs / 1e-5), atol=1e-6)
    assert np.allclose(ps / 1e3, np.round(ps / 1e3), atol=1e-9)


# ---------------------------------------------------------------------------- determinism
def test_bit_identical_for_identical_inputs(params):
    sens = dataclasses.replace(params.sensors, position_noise=1e-5, pressure_noise=1e4)
    p = dataclasses.replace(params, sensors=sens)
    rng = np.random.default_rng(7)
    u = rng.uniform(-1, 1, 300)

    def trace(seed):
        plant = ValveControlledCylinder(p, ForceProfile.step(1000.0, 0.1), seed=seed)
        out = []
        for uk in u:
            plant.step(np.array([uk]), DT)
            m = plant.measure()
            out.append(plant.state + (m.position[0], m.head_pressure[0]))
        return np.array(out)

    a, b, c = trace(0), trace(0), trace(1)
    assert np.array_equal(a, b)
    assert np.array_equal(a[:, :6], c[:, :6]) and not np.array_equal(a[:, 6:], c[:, 6:])


# ---------------------------------------------------------------------------- interface and bad input
def test_interface(params):
    plant = ValveControlledCylinder(params, ForceProfile.step(1000.0, 2.0))
    assert plant.names == ("cylinder",) and plant.command_mode == "spool"
    assert plant.external_force() == params.constant_load
    run(plant, 0.0, 2.0)
    assert plant.time == pytest.approx(2.0)
    assert plant.external_force() == pytest.approx(params.constant_load + 1000.0)
    m = plant.measure()
    assert m.position.shape == (1,) and m.supply_pressure == params.valve.supply_pressure


@pytest.mark.parametrize("cmd, dt", [([math.nan], DT), ([math.inf], DT), ([0.1, 0.2], DT), ([0.1], 0.0),
                                     ([0.1], -1e-3), ([0.1], math.nan)])
def test_bad_step_input_raises(params, cmd, dt):
    plant = ValveControlledCylinder(params)
    with pytest.raises(ValueError):
        plant.step(np.array(cmd), dt)


def test_bad_reset_and_config(params):
    plant = ValveControlledCylinder(params)
    with pytest.raises(ValueError):
        plant.reset(params.geometry.stroke + 0.1)
    with pytest.raises(ValueError):
        plant.reset(math.nan)
    data = cfg.load_yaml(CONFIG)["plant"]
    bad = dict(data, mass=-1.0)
    with pytest.raises(cfg.ConfigError, match="mass"):
        cfg.from_mapping(CylinderPlantParams, bad, "plant")
    bad = {k: v for k, v in data.items() if k != "bulk_modulus"}
    with pytest.raises(cfg.ConfigError, match="plant.bulk_modulus"):
        cfg.from_mapping(CylinderPlantParams, bad, "plant")
    bad = dict(data, valve=dict(data["valve"], overlap=1.2))
    with pytest.raises(cfg.ConfigError, match="overlap"):
        cfg.from_mapping(CylinderPlantParams, bad, "plant")


def test_configured_substep_is_inside_rk4_stability(params):
    rep = ValveControlledCylinder(params).stability_report(DT)
    assert all(v < 2.5 for v in rep.values()), rep


# ---------------------------------------------------------------------------- force profiles
def test_force_profile_components():
    fp = ForceProfile.from_mapping({"components": [
        {"kind": "step", "amplitude": 1000.0, "start_time": 2.0},
        {"kind": "ramp", "amplitude": -200.0, "start_time": 1.0, "duration": 2.0},
        {"kind": "sine", "amplitude": 50.0, "frequency": 1.0, "start_time": 0.5, "end_time": 4.0}]})
    assert fp(1.99) == pytest.approx(-99.0 + 50.0 * math.sin(2 * math.pi * 1.49))
    assert fp(2.0) == pytest.approx(1000.0 - 100.0 + 50.0 * math.sin(2 * math.pi * 1.5))
    assert fp(10.0) == pytest.approx(800.0)
    assert ForceProfile()(3.0) == 0.0
    assert ForceProfile.step(1000.0, 2.0)(2.0) == 1000.0 and ForceProfile.step(1000.0, 2.0)(1.999) == 0.0


def test_force_profile_bad_config():
    with pytest.raises(cfg.ConfigError, match="kind"):
        ForceProfile.from_mapping([{"kind": "square", "amplitude": 1.0}])
    with pytest.raises(cfg.ConfigError):
        ForceProfile.from_mapping([{"kind": "ramp", "amplitude": 1.0, "duration": 0.0}])
    with pytest.raises(ValueError):
        ForceComponent("step", math.nan)


# ---------------------------------------------------------------------------- integrator
def test_rk4_is_fourth_order_and_unrolled_variant_is_bit_identical(params):
    from ehm.plant.integrators import rk4_steps, rk4_steps6

    def decay(t, y):  # ẏ = −y + cos t, y(0) = 0: y = (sin t + cos t − e^{−t})/2
        return tuple(-v + math.cos(t) for v in y)

    exact = 0.5 * (math.sin(1.0) + math.cos(1.0) - math.exp(-1.0))
    errs = [abs(rk4_steps(decay, 0.0, (0.0,), 1.0 / n, n)[1][0] - exact) for n in (10, 20)]
    assert errs[0] / errs[1] == pytest.approx(16.0, rel=0.1)
    plant = ValveControlledCylinder(params)
    rhs = plant.make_rhs(0.4)
    assert rk4_steps(rhs, 0.0, plant.state, 1e-3, 50, plant.project) == \
        rk4_steps6(rhs, 0.0, plant.state, 1e-3, 50, plant.project)
