"""WorkingArmPlant on the real arm mechanics: accuracy vs Radau, statics, flow tracking, interface."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ehm.plant import ForceProfile, WorkingArmPlant
from ehm.plant.integrators import reference_solution

DT = 1e-3


def run(plant, q, seconds):
    for _ in range(int(round(seconds / DT))):
        plant.step(np.asarray(q, dtype=float), DT)


def test_matches_radau_reference_over_2s_with_reversals(hyd, dyn):
    """Fixed-step RK4 at the configured substeps vs Radau (rtol 1e-9) on the SAME rhs. The flow command
    is held for 10 ms at a time (still stepped at 1 ms) so that the reference restarts 200 times."""
    plant = WorkingArmPlant(hyd, dyn)
    hold, n_hold = 10, 200
    cmds = []
    for k in range(n_hold):
        t = k * hold * DT
        cmds.append((2.5e-4 * math.sin(2 * math.pi * 0.8 * t), -2.0e-4 * math.sin(2 * math.pi * 1.1 * t),
                     1.5e-4 * math.sin(2 * math.pi * 1.6 * t + 0.5)))
    y0 = plant.state
    fixed = []
    for k in range(n_hold):
        for _ in range(hold):
            plant.step(np.array(cmds[k]), DT)
        fixed.append(plant.state)
    spools = [plant.circuit.spool_commands(c) for c in cmds]
    ref = reference_solution(lambda k: plant.make_rhs(spools[k]), y0, hold * DT, n_hold, project=plant.project)
    fixed, ref = np.array(fixed), np.array(ref)
    n = plant.n
    xs_f = np.array([[dyn.kinematics.cylinder_position(i, row[i]) for i in range(n)] for row in fixed])
    xs_r = np.array([[dyn.kinematics.cylinder_position(i, row[i]) for i in range(n)] for row in ref])
    qd = fixed[:, n:2 * n]
    assert np.all(qd.max(axis=0) > 0.01) and np.all(qd.min(axis=0) < -0.01), "needs reversals on every joint"
    err_x = np.max(np.abs(xs_f - xs_r), axis=0) / np.max(np.abs(xs_r), axis=0)
    assert np.all(err_x < 1e-4), err_x
    for k in range(n):  # head and rod pressures of every section
        for j in (2 * n + 5 * k, 2 * n + 5 * k + 1):
            err = np.max(np.abs(fixed[:, j] - ref[:, j])) / np.max(np.abs(ref[:, j]))
            assert err < 1e-4, (k, j, err)


def test_static_holding_balances_gravity(hyd, dyn):
    secs = tuple(dataclasses.replace(s, leakage=0.0) for s in hyd.sections)
    plant = WorkingArmPlant(dataclasses.replace(hyd, sections=secs), dyn)
    x0 = [0.2, 0.15, 0.1]
    plant.reset(x0)
    run(plant, [0.0, 0.0, 0.0], 0.5)
    s = plant.true_state()
    assert np.allclose(s.position, x0, atol=1e-6)
    f_static = dyn.static_cylinder_forces(s.q)
    assert np.allclose(s.cylinder_force, f_static, rtol=1e-3)


def test_commanded_flow_sets_the_cylinder_velocity(hyd, dyn):
    """LS with margin on the real arm. Ideal pump/compensator: the head flow equals the command and
    the head-chamber oil balance Q·T = A·Δx + (V/βe)·Δp closes (the boom rides on a lightly damped oil
    spring, so the instantaneous velocity oscillates around Q/A). Configured lags: the head flow settles
    to the command."""
    secs = tuple(dataclasses.replace(s, leakage=0.0) for s in hyd.sections)
    ideal = dataclasses.replace(hyd, sections=secs, pump=dataclasses.replace(hyd.pump, lag=0.0),
                                compensator=dataclasses.replace(hyd.compensator, lag=0.0))
    q_cmd = 2.0e-4
    c = dyn.cylinders[0]
    plant = WorkingArmPlant(ideal, dyn)
    plant.reset([0.05, 0.2, 0.15])
    run(plant, [q_cmd, 0.0, 0.0], 0.5)
    a = plant.true_state()
    run(plant, [q_cmd, 0.0, 0.0], 1.0)
    b = plant.true_state()
    assert b.head_flow[0] == pytest.approx(q_cmd, rel=1e-9)
    v_mean = ideal.sections[0].dead_volume_head + c.head_area * 0.5 * (a.position[0] + b.position[0])
    oil = c.head_area * (b.position[0] - a.position[0]) + v_mean / ideal.bulk_modulus * (b.head_pressure[0] - a.head_pressure[0])
    assert oil == pytest.approx(q_cmd * 1.0, rel=2e-3)
    assert b.supply_pressure >= b.load_sensing_pressure + 0.99 * hyd.pump.margin

    plant = WorkingArmPlant(hyd, dyn)
    plant.reset([0.05, 0.2, 0.15])
    run(plant, [q_cmd, 0.0, 0.0], 2.5)
    assert plant.true_state().head_flow[0] == pytest.approx(q_cmd, rel=3e-2)


def test_interface_and_measurements(hyd, dyn):
    plant = WorkingArmPlant(hyd, dyn, force_profile=ForceProfile.step(500.0, 0.005))
    assert plant.names == ("boom", "arm", "tilt") and plant.command_mode == "flow"
    run(plant, [1e-4, -1e-4, 5e-5], 0.02)
    m = plant.measure()
    s = plant.true_state()
    assert m.position.shape == (3,) and np.array_equal(m.position, s.position)
    assert m.supply_pressure == s.supply_pressure and m.pump_flow == s.pump_flow > 0
    assert m.load_sensing_pressure == s.load_sensing_pressure
    q, qd = plant.joint_state()
    assert plant.tipping_moment() == pytest.approx(dyn.tipping_moment(q, qd))
    assert np.allclose(plant.external_force(), [500.0, 0.0, 0.0])
    assert plant.time == pytest.approx(0.02, abs=1e-12)


def test_deterministic(hyd, dyn):
    def trace():
        plant = WorkingArmPlant(hyd, dyn)
        rng = np.random.default_rng(4)
        for _ in range(100):
            plant.step(rng.uniform(-3e-4, 3e-4, 3), DT)
        return plant.state

    assert trace() == trace()


def test_bad_inputs(hyd, dyn):
    plant = WorkingArmPlant(hyd, dyn)
    with pytest.raises(ValueError):
        plant.step(np.array([math.inf, 0, 0]), DT)
    with pytest.raises(ValueError):
        plant.reset([0.1, 0.1])
    with pytest.raises(ValueError):
        WorkingArmPlant(hyd, dyn, force_profile=[None, None])
    bad = dataclasses.replace(hyd, sections=hyd.sections[:2])
    with pytest.raises(ValueError):
        WorkingArmPlant(bad, dyn)


@given(st.lists(st.tuples(st.floats(-6e-4, 6e-4), st.floats(-6e-4, 6e-4), st.floats(-6e-4, 6e-4),
                          st.integers(20, 300)), min_size=2, max_size=5))
@settings(deadline=None, max_examples=6)
def test_pressures_and_strokes_stay_bounded_on_the_real_arm(hyd, dyn, sequence):
    """Random flow sequences, including end-stop hits: pressures in [cavitation, relief], supply ≤ cut-off,
    pump flow ≤ max, rods within a millimetre of their strokes."""
    plant = WorkingArmPlant(hyd, dyn)
    pl = hyd.pressure_limits
    strokes = np.array([c.stroke for c in dyn.cylinders])
    for a, b, c, n in sequence:
        for _ in range(n):
            plant.step(np.array([a, b, c]), DT)
        s = plant.true_state()
        for p in (s.head_pressure, s.rod_pressure):
            assert np.all(p >= pl.cavitation_pressure) and np.all(p <= pl.relief_pressure)
        assert s.supply_pressure <= hyd.pump.max_pressure * (1 + 1e-9)
        assert s.pump_flow <= hyd.pump.max_flow * (1 + 1e-6)
        assert np.all(s.position > -1e-3) and np.all(s.position < strokes + 1e-3)


def test_end_stop_holds_the_tilt_cylinder(hyd, dyn):
    plant = WorkingArmPlant(hyd, dyn)
    run(plant, [0.0, 0.0, 3e-4], 2.0)
    s = plant.true_state()
    stroke = dyn.cylinders[2].stroke
    assert stroke <= s.position[2] < stroke + 1e-3
    assert abs(s.velocity[2]) < 1e-3
