"""Machine-derived bounds (issue 15): the formulas against hand calculations, the constrained planner's
bounds in force, the operator limit (validated, never loosening) and the tipping governor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm.config import CONFIG_DIR
from ehm.planning.constrained import (MachineBoundsParams, MachineConstrainedPlanner, OperatorLimit,
                                      TippingGovernor, envelope_of, updated_operator_limit)
from ehm.planning.machine_bounds import (Envelope, available_pressure, force_margin_acceleration_bounds,
                                         section_velocity_bounds, tipping_acceleration_bounds)
from ehm.planning.machine_model import MachineModel
from ehm.planning.nonlinear_filter import NonlinearFilterPlanner
from ehm.signals import CylinderMeasurement

MACHINE = CONFIG_DIR / "machine" / "wheel_loader_arm.yaml"
HYD = CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml"


@pytest.fixture(scope="module")
def model():
    return MachineModel.from_files(MACHINE, HYD)


def test_velocity_bounds_by_hand():
    # boom 80/45 mm: A_head = π·0.04² = 5.0265e-3 m², A_rod = π(0.04² − 0.0225²) = 3.4361e-3 m²
    ah, ar = math.pi * 0.04 ** 2, math.pi * (0.04 ** 2 - 0.0225 ** 2)
    vmin, vmax = section_velocity_bounds([5.0e-4], [3.5e-4], [ah], [ar])
    assert vmax[0] == pytest.approx(0.099472, abs=1e-6)      # 5.0e-4 / 5.0265e-3
    assert vmin[0] == pytest.approx(-0.101859, abs=1e-6)     # −3.5e-4 / 3.4361e-3
    with pytest.raises(ValueError, match="flow_rod"):
        section_velocity_bounds([5e-4], [-1.0], [ah], [ar])


def test_model_reads_the_data_sheets(model):
    vmin, vmax = model.velocity_bounds()
    np.testing.assert_allclose(vmax, [0.0994718, 0.1347343, 0.1680676], rtol=1e-6)
    np.testing.assert_allclose(vmin, [-0.1018592, -0.1429001, -0.1909859], rtol=1e-6)
    assert model.pump_flow_max == 7.5e-4
    assert model.p_avail == 1.9e7                             # min(200, 250 bar) − 10 bar


def test_available_pressure_by_hand():
    assert available_pressure(2.0e7, 2.5e7, 1.0e6) == 1.9e7
    assert available_pressure(3.0e7, 2.5e7, 1.0e6) == 2.4e7   # the relief is lower
    with pytest.raises(ValueError, match="compensator_drop"):
        available_pressure(2.0e7, 2.5e7, 2.5e7)


def test_force_margin_by_hand():
    ah, ar = 5.0e-3, 3.5e-3
    lo, hi = force_margin_acceleration_bounds(1.9e7, [5.0e6], [1.0e6], [ah], [ar], [1000.0], 1e-3)
    assert hi[0] == pytest.approx((1.9e7 - 5.0e6) * ah / 1000.0)     # 70 m/s²
    assert lo[0] == pytest.approx(-(1.9e7 - 1.0e6) * ar / 1000.0)    # −63 m/s²
    lo, hi = force_margin_acceleration_bounds(1.9e7, [2.0e7], [1.0e6], [ah], [ar], [1000.0], 1e-3)
    assert hi[0] == 1e-3                                              # margin used up: the floor


def test_tipping_bounds_by_hand():
    # margin −M − M_r = 7000 − 1000 = 6000 N m, split over 3 cylinders: 2000 N m each
    lo, hi = tipping_acceleration_bounds(-7000.0, 1000.0, [2000.0, -500.0, 0.0], 1e-3)
    assert hi[0] == pytest.approx(1.0) and lo[0] == -math.inf
    assert lo[1] == pytest.approx(-4.0) and hi[1] == math.inf
    assert lo[2] == -math.inf and hi[2] == math.inf
    lo, hi = tipping_acceleration_bounds(500.0, 0.0, [2000.0, -500.0, 1.0], 1e-3)   # already tipping
    assert hi[0] == 1e-3 and lo[1] == -1e-3


def test_moved_mass_and_tipping_sensitivity_are_the_dynamics(model):
    x = np.array([0.33, 0.29, 0.08])
    q = model.dynamics.joint_angles(x)
    r = model.dynamics.kinematics.joint_jacobian(q)
    m = model.moved_mass(x)
    assert m == pytest.approx(np.diag(model.dynamics.mass_matrix(q)) / r ** 2)
    k = model.tipping_sensitivity(x)
    # a cylinder acceleration a_j: q̈_j = a_j / r_j, moment change linear in it
    for j in range(3):
        qdd = np.zeros(3)
        qdd[j] = 0.3 / r[j]
        dm = model.dynamics.tipping_moment(q, None, qdd) - model.dynamics.tipping_moment(q)
        assert dm == pytest.approx(0.3 * k[j], rel=1e-9)


def _meas(x, ph, pr):
    return CylinderMeasurement(np.asarray(x, float), np.zeros(3), np.asarray(ph, float), np.asarray(pr, float))


def _planner(model, caps=None, reserve=None):
    caps = caps or Envelope((-0.2,) * 3, (0.2,) * 3, (-0.5,) * 3, (0.5,) * 3)
    inner = NonlinearFilterPlanner(0.01, caps.v_min, caps.v_max, caps.a_min, caps.a_max, backend="python")
    return MachineConstrainedPlanner(inner, model, caps, MachineBoundsParams(tipping_reserve=reserve))


def test_bounds_in_force_are_the_tightest(model):
    p = _planner(model)
    x0 = [0.33, 0.29, 0.08]
    p.reset(x0)
    vmin, vmax = model.velocity_bounds()
    s = p.step(x0)
    np.testing.assert_array_equal(s.velocity_max, np.minimum(vmax, 0.2))
    np.testing.assert_array_equal(s.velocity_min, np.maximum(vmin, -0.2))
    # the boom's head side at the available pressure: no authority left extending (the floor)
    p.observe(_meas(x0, [1.9e7, 5e6, 5e6], [1e6] * 3), -7000.0)
    s = p.step(x0)
    assert s.acceleration_max[0] == 1e-3 and s.acceleration_max[1] == 0.5
    assert s.acceleration_min[0] == -0.5


def test_operator_limit_scales_and_caps_and_never_loosens(model):
    p = _planner(model)
    p.reset([0.33, 0.29, 0.08])
    vmin, vmax = model.velocity_bounds()
    p.set_operator_limit(OperatorLimit(0.5, (math.inf, 0.05, math.inf)))
    s = p.step([0.33, 0.29, 0.08])
    np.testing.assert_allclose(s.velocity_max, [0.5 * vmax[0], 0.05, 0.5 * vmax[2]])
    np.testing.assert_allclose(s.velocity_min, [0.5 * vmin[0], -0.05, 0.5 * vmin[2]])
    for bad in (OperatorLimit(1.5), OperatorLimit(0.0), OperatorLimit(math.nan), OperatorLimit(True),
                OperatorLimit(1.0, (0.1,)), OperatorLimit(1.0, (0.1, -0.1, 0.1)), OperatorLimit("0.5")):
        with pytest.raises(ValueError):
            p.set_operator_limit(bad)
    assert p.operator_limit == OperatorLimit(0.5, (math.inf, 0.05, math.inf))    # the limit in force stays
    with pytest.raises(ValueError, match="set_operator_limit"):
        p.set_limits(v_max=1.0)


def test_limit_parameters_update():
    cur = OperatorLimit()
    new = updated_operator_limit(cur, 3, {"limits.speed_scale": 0.5})
    assert new == OperatorLimit(0.5, ())
    new = updated_operator_limit(new, 3, {"limits.speed_cap": [0.1, math.inf, 0.2]})
    assert new == OperatorLimit(0.5, (0.1, math.inf, 0.2))
    for bad in ({"limits.speed_scale": 2.0}, {"limits.speed_scale": -1.0}, {"limits.speed_cap": [0.1]},
                {"limits.speed_cap": 3.0}, {"limits.speed_cap": [0.1, 0.0, 0.1]}):
        with pytest.raises(ValueError, match="live limit rejected"):
            updated_operator_limit(new, 3, bad)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       st.lists(st.floats(0.01, 1.0), min_size=3, max_size=3),
       st.floats(0.01, 1.0), st.lists(st.floats(0.001, 10.0), min_size=3, max_size=3))
def test_operator_limit_never_loosens(vscale, vhi, scale, caps):
    env = Envelope(tuple(-v for v in vhi), tuple(vhi), (-0.5,) * 3, (0.5,) * 3)
    out = OperatorLimit(scale, tuple(caps)).validated(3).apply(env)
    assert all(a >= b for a, b in zip(out.v_min, env.v_min)) and all(a <= b for a, b in zip(out.v_max, env.v_max))
    assert all(v < 0 < w for v, w in zip(out.v_min, out.v_max))
    assert out.a_min == env.a_min and out.a_max == env.a_max


def test_bad_observation_is_rejected_and_the_last_kept(model):
    p = _planner(model)
    good = _meas([0.33, 0.29, 0.08], [5e6] * 3, [1e6] * 3)
    p.observe(good, -7000.0)
    with pytest.raises(ValueError, match="head_pressure"):
        p.observe(_meas([0.33, 0.29, 0.08], [np.nan, 5e6, 5e6], [1e6] * 3), -7000.0)
    with pytest.raises(ValueError, match="tipping"):
        p.observe(good, math.inf)
    assert p._obs[1].tolist() == [5e6] * 3


def test_tipping_governor_keeps_the_reserve(model):
    x0 = np.array([0.35, 0.39, 0.10])     # tool near the machine: M ≈ −8.3 kN m
    far = np.array([0.27, 0.01, 0.10])    # arm cylinder retracted, tool 2.9 m out: M ≈ −6.0 kN m
    m0, m_far = model.static_tipping_moment(x0), model.static_tipping_moment(far)
    assert m0 < -7000.0 < m_far
    gov = TippingGovernor(model, 7000.0)
    gov.observe(x0, m0 + 100.0)           # the measurement reads 100 N m more than the model
    assert gov.predicted(x0) == pytest.approx(m0 + 100.0)
    xg, governed = gov.govern(x0, far)
    assert governed and gov.admissible(xg) and not gov.admissible(far)
    # on the segment, as far as the reserve allows (to the bisection's resolution 2^-14)
    lam = (xg - x0)[:2] / (far - x0)[:2]
    assert lam[0] == pytest.approx(lam[1]) and 0.0 < lam[0] < 1.0
    assert not gov.admissible(x0 + (lam[0] + 2.0 ** -13) * (far - x0))
    xg, governed = gov.govern(x0, x0 + 0.01)   # an admissible reference passes unchanged
    assert not governed and np.array_equal(xg, x0 + 0.01)


def test_governed_planner_never_plans_past_the_reserve(model):
    x0 = np.array([0.35, 0.39, 0.10])
    far = np.array([0.27, 0.01, 0.10])
    p = _planner(model, reserve=7000.0)
    p.reset(x0)
    worst = -math.inf
    for _ in range(600):   # the machine follows the plan exactly: measured = planned
        p.observe(_meas(p.position, [5e6] * 3, [1e6] * 3), model.static_tipping_moment(p.position))
        s = p.step(far)
        worst = max(worst, model.static_tipping_moment(s.position))
    assert worst <= -7000.0 + 1e-6
    assert model.static_tipping_moment(p.position) > -7000.0 - 50.0   # and went as far as it may


def test_envelope_of_scenario_caps():
    from ehm.sim.scenario import load_runs
    from ehm.sim import build

    sc = load_runs(CONFIG_DIR / "scenarios" / "arm_square_8s.yaml")["C1"]
    caps = envelope_of(sc.planner)
    env = build.planner_envelope(sc)        # what MotionLimits.of() must get with bounds: machine
    vmin, vmax = build.machine_model(sc).velocity_bounds()
    assert env.v_max == tuple(np.minimum(vmax, caps.v_max)) and env.v_min == tuple(np.maximum(vmin, caps.v_min))
    from ehm.command import MotionLimits
    assert MotionLimits.of(env).v_max == env.v_max
