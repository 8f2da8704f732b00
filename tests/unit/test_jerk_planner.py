"""Third-order (jerk-limited) nonlinear-filter planner (issue 15, item 5): the braking model against
closed forms, the dead-beat landing, rest-to-rest arrival against Ruckig's time-optimal third-order
duration, zero violations of any bound (hypothesis), moving references, time-varying bounds, backends
bit for bit, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from ehm.planning import jerk_law as law
from ehm.planning.jerk_filter import JerkFilterPlanner

T = 0.01
#: Rest-to-rest arrival: at most this many steps after Ruckig's continuous-time optimum (measured over
#: 600 random cases: median 4, 99th percentile 9, max 25; the law rides a continuous braking curve one
#: period short and lands with three dead-beat steps).
ARRIVAL_STEPS_AFTER_RUCKIG = 30
TOL = 1e-12


def test_stop_distance_closed_form():
    # from (v, a) = (0.1, 0) with symmetric jerk 2 and no active acceleration bound: a triangular
    # deceleration of 2·√(v/J), point-symmetric velocity → distance v·√(v/J)
    d = law.stop_position(0.0, 0.1, 0.0, -0.5, 0.5, -2.0, 2.0)
    assert d == pytest.approx(0.1 * math.sqrt(0.1 / 2.0), rel=1e-12)
    # with the acceleration bound 0.2 active: ramp 0.1 s (Δv 0.01), hold, ramp 0.1 s; hold Δv = 0.08
    # over 0.4 s; distance = 0.1·0.1 − 2·0.1³/6 + 0.09·0.4 − 0.2·0.4²/2 + 0.01·0.1 − 0.2·0.1²/2 + 2·0.1³/6
    d = law.stop_position(0.0, 0.1, 0.0, -0.2, 0.2, -2.0, 2.0)
    expect = (0.1 * 0.1 - 2 * 0.1 ** 3 / 6) + (0.09 * 0.4 - 0.2 * 0.4 ** 2 / 2) + \
        (0.01 * 0.1 - 0.2 * 0.1 ** 2 / 2 + 2 * 0.1 ** 3 / 6)
    assert d == pytest.approx(expect, rel=1e-12)
    assert law.stop_position(0.3, 0.0, 0.0, -0.5, 0.5, -2.0, 2.0) == 0.3


def test_stop_extreme_sees_a_passing_stop():
    # moving up slowly while decelerating hard: the velocity reverses before the acceleration is back at
    # zero; the highest point is reached when ė = 0, above where the stop ends
    e, v, a = 0.0, 1e-3, -0.2
    top = law.stop_extreme(e, v, a, -0.5, 0.5, -2.0, 2.0, 1.0)
    assert top > law.stop_position(e, v, a, -0.5, 0.5, -2.0, 2.0)
    # ė(t) = v + a t + J t²/2 = 0 first at t* (jerk +2 brings a back): the position there
    t = (-a - math.sqrt(a * a - 2 * 2.0 * v)) / 2.0
    assert top == pytest.approx(v * t + a * t * t / 2 + 2.0 * t ** 3 / 6, rel=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(-1e-2, 1e-2), st.floats(-0.1, 0.1), st.floats(-1.0, 1.0))
def test_deadbeat_lands_in_three_steps(e, v, a):
    jerks = law.deadbeat(T, e, v, a)
    for j in jerks:
        e, v, a = e + T * v + T * T * a / 2 + T ** 3 * j / 6, v + T * a + T * T * j / 2, a + T * j
    assert abs(e) < 1e-13 and abs(v) < 1e-11 and abs(a) < 1e-9


def _ruckig_duration(d, vmin, vmax, amin, amax, jmax):
    ruckig = pytest.importorskip("ruckig")
    r = ruckig.Ruckig(1, T)
    inp, out = ruckig.InputParameter(1), ruckig.OutputParameter(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.max_velocity, inp.min_velocity = [vmax], [vmin]
    inp.max_acceleration, inp.min_acceleration = [amax], [amin]
    inp.max_jerk = [jmax]
    r.update(inp, out)
    return out.trajectory.duration


def _run(p, target, n, vd=0.0):
    X, V, A, J = [], [], [], []
    for _ in range(n):
        s = p.step(target, vd)
        X.append(s.position.copy())
        V.append(s.velocity.copy())
        A.append(p.acceleration)
        J.append(p.jerk)
    return np.array(X), np.array(V), np.array(A), np.array(J)


def _check_bounds(V, A, J, vmin, vmax, amin, amax, jmax):
    assert np.all(V <= vmax + TOL) and np.all(V >= vmin - TOL), (V.min(), V.max())
    assert np.all(A <= amax + TOL) and np.all(A >= amin - TOL), (A.min(), A.max())
    assert np.all(np.abs(J) <= jmax + TOL), np.abs(J).max()


bounds = st.tuples(st.floats(0.02, 0.3), st.floats(0.02, 0.3), st.floats(0.1, 3.0), st.floats(0.1, 3.0),
                   st.floats(0.5, 50.0))


@settings(max_examples=50, deadline=None)
@given(bounds, st.floats(1e-5, 0.3), st.sampled_from([-1.0, 1.0]))
# found by hypothesis: a_max < j_max·T/4, the braking step through a = 0 ends clipped at a_max (v_min was
# crossed by 7.4e-7 m/s before the braking jerk of the jerk box was capped at 4·a_max/T)
@example((0.25, 0.125, 0.1015625, 1.046875, 41.0), 0.25, -1.0)
def test_rest_to_rest_arrival_against_ruckig(b, dist, sign):
    vmax, vn, amax, an, jmax = b
    vmin, amin = -vn, -an
    d = sign * dist
    tr = _ruckig_duration(d, vmin, vmax, amin, amax, jmax)
    n = int(tr / T) + ARRIVAL_STEPS_AFTER_RUCKIG + 5
    p = JerkFilterPlanner(T, vmin, vmax, amin, amax, -jmax, jmax, backend="numba")
    X, V, A, J = _run(p, d, n)
    _check_bounds(V, A, J, vmin, vmax, amin, amax, jmax)
    assert np.max((X[:, 0] - d) * sign) <= 1e-12 * dist + 1e-15, "overshoot"
    away = np.nonzero(np.abs(X[:, 0] - d) > 1e-9 * dist)[0]
    arrival = int(away[-1]) + 2 if away.size else 1        # steps until x_p stays on the target
    assert arrival <= tr / T + ARRIVAL_STEPS_AFTER_RUCKIG, (arrival, tr / T)
    assert arrival >= math.floor(tr / T + 1e-9)          # never faster than the continuous optimum
    assert abs(V[-1, 0]) < 1e-9 and abs(A[-1, 0]) < 1e-7


# Known defect, found by hypothesis's random exploration (dev profile) after the merge: with the lowest jerk
# bound of the range and a distance too short for any velocity or acceleration bound to bind (a pure
# jerk profile, 4·t1 ≈ 2.2 s), the planner stops ≈ 0.4 mm short on the braking curve's one-period lead and
# creeps the rest at ≈ 2 mm/s: it arrives 31-39 steps after Ruckig's optimum instead of ≤ 30. In a scan
# of 800 random cases (j_max 0.5-50 m/s³) these were the only ones. Strict: it fails once fixed.
@pytest.mark.xfail(strict=True, reason="known: low-jerk pure-jerk profiles land 31-39 steps after Ruckig")
@pytest.mark.parametrize("b, dist, sign", [((0.25, 0.25, 1.0, 1.0, 0.5), 0.15773634812577556, -1.0),
                                           # explore profile, 2026-12-20: 181 steps against Ruckig's 148.3
                                           ((0.25, 0.25, 1.0, 1.0, 0.5), 0.050986371370516946, -1.0)])
def test_low_jerk_arrival_is_late_known_defect(b, dist, sign):
    test_rest_to_rest_arrival_against_ruckig.hypothesis.inner_test(b, dist, sign)


@settings(max_examples=20, deadline=None)
@given(bounds, st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.05, 0.05), st.integers(5, 80)),
                        min_size=1, max_size=6))
@example((0.25, 0.0625, 0.109375, 2.0, 45.0), [(0.5, 0.0, 5), (0.0, 0.0, 5)])
def test_moving_references_and_changing_bounds_never_violate(b, legs):
    vmax, vn, amax, an, jmax = b
    p = JerkFilterPlanner(T, -vn, vmax, -an, amax, -jmax, jmax, n_axes=2, backend="numba")
    for target, vel, n in legs:
        # a reference moving at constant velocity, and a bound change that only tightens acceleration
        X, V, A, J = _run(p, (target, -target), n, vd=vel)
        _check_bounds(V, A, J, -vn, vmax, -an, amax, jmax)
    p.set_limits(a_min=-0.5 * an, a_max=0.5 * amax)
    X, V, A, J = _run(p, (0.0, 0.0), 200)
    assert np.all(np.abs(J) <= jmax + TOL)


def test_shrunk_velocity_bound_brakes_at_the_jerk_bound():
    p = JerkFilterPlanner(T, -0.1, 0.1, -0.5, 0.5, -2.0, 2.0, backend="python")
    _run(p, 10.0, 200)                                 # cruising at 0.1 m/s
    assert p.velocity[0] == pytest.approx(0.1)
    p.set_limits(v_min=-0.05, v_max=0.05)
    X, V, A, J = _run(p, 10.0, 200)
    assert np.all(np.abs(J) <= 2.0 + TOL) and np.all(A >= -0.5 - TOL)
    reached = int(np.argmax(V[:, 0] <= 0.05 + TOL))
    assert reached > 0 and np.all(np.diff(V[:reached + 1, 0]) < 0.0)      # braking, monotone
    assert np.all(V[reached:, 0] <= 0.05 + TOL) and V[-1, 0] == pytest.approx(0.05, abs=1e-7)   # cruising


def test_backends_bit_identical():
    pytest.importorskip("numba")
    rng = np.random.default_rng(3)
    ps = [JerkFilterPlanner(T, [-0.1, -0.2, -0.05], [0.12, 0.1, 0.08], -0.4, [0.3, 0.6, 0.5], -3.0, 3.0,
                            backend=b) for b in ("python", "numba")]
    assert [p.backend for p in ps] == ["python", "numba"]
    for k in range(300):
        if k % 40 == 0:
            tgt = tuple(rng.uniform(-0.2, 0.2, 3).tolist())
            vd = tuple(rng.uniform(-0.02, 0.02, 3).tolist())
        outs = [p.step(tgt, vd) for p in ps]
        assert all(np.array_equal(getattr(outs[0], f), getattr(outs[1], f))
                   for f in ("position", "velocity", "acceleration"))
        assert np.array_equal(ps[0].jerk, ps[1].jerk)


def test_mean_acceleration_reproduces_the_velocity():
    p = JerkFilterPlanner(T, -0.1, 0.1, -0.5, 0.5, -2.0, 2.0, backend="python")
    v0 = p.velocity[0]
    s = p.step(0.2)
    assert s.velocity[0] == pytest.approx(v0 + T * s.acceleration[0], abs=1e-15)


def test_bad_input():
    with pytest.raises(ValueError, match="symmetric"):
        JerkFilterPlanner(T, -0.1, 0.1, -0.5, 0.5, -1.0, 2.0)
    with pytest.raises(ValueError, match="j_min < 0"):
        JerkFilterPlanner(T, -0.1, 0.1, -0.5, 0.5, 1.0, 2.0)
    with pytest.raises(ValueError, match="synchronised"):
        JerkFilterPlanner(T, -0.1, 0.1, -0.5, 0.5, -2.0, 2.0, synchronised=True)
    p = JerkFilterPlanner(T, -0.1, 0.1, -0.5, 0.5, -2.0, 2.0, n_axes=2)
    p.reset([0.1, 0.2])
    for bad in (math.nan, [0.1, math.inf], [0.1, 0.2, 0.3], "x"):
        with pytest.raises(ValueError):
            p.step(bad)
    np.testing.assert_array_equal(p.position, [0.1, 0.2])     # nothing moved
    with pytest.raises(ValueError):
        p.set_limits(v_max=-1.0)
    assert p.limits[1].tolist() == [0.1, 0.1]


def test_pump_share_keeps_every_direction_combination_inside_the_budget():
    from ehm.planning.flow_budget import FlowBudget

    fb = FlowBudget(6e-4, [5e-3, 3e-3], [3.4e-3, 2e-3])
    p = JerkFilterPlanner(T, [-0.1, -0.14], [0.1, 0.13], -0.5, 0.5, -5.0, 5.0, flow_budget=fb)
    vmin, vmax, _, _ = p.limits
    for s0 in (vmin[0], vmax[0]):
        for s1 in (vmin[1], vmax[1]):
            assert fb.flow([s0, s1]) <= 6e-4 * (1 + 1e-12)
