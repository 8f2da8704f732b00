"""Oracle tests of the discrete nonlinear-filter planner (ehm.planning.nonlinear_filter)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ehm.planning import NonlinearFilterPlanner, filter_acceleration
from ehm.signals import PlannedSample

REL = 1e-12
ARRIVE = 1e-9

periods = st.sampled_from([0.002, 0.005, 0.01, 0.02])
vel_bound = st.floats(0.05, 0.5)
acc_bound = st.floats(0.2, 5.0)


# ------------------------------------------------------------------ oracles
def n_min_symmetric(d: float, v: float, a: float, T: float) -> int:
    """planner.md §5: min N with Dmax(N) >= d, vb_k = min(k T a, v, (N-k) T a)."""
    def dmax(N):
        vb = [min(k * T * a, v, (N - k) * T * a) for k in range(N + 1)]
        return T * sum(0.5 * (vb[k] + vb[k + 1]) for k in range(N))
    N = max(1, int(t_star(d, v, a, a) / T) - 3)
    while dmax(N) < d * (1.0 - 1e-13):
        N += 1
    return N


def t_star(d: float, v: float, a_acc: float, a_dec: float) -> float:
    """Continuous-time rest-to-rest minimum time (planner.md §5, asymmetric closed form)."""
    if d <= 0.5 * v * v * (1.0 / a_acc + 1.0 / a_dec):
        vp = math.sqrt(2.0 * d * a_acc * a_dec / (a_acc + a_dec))
        return vp * (1.0 / a_acc + 1.0 / a_dec)
    return d / v + 0.5 * v * (1.0 / a_acc + 1.0 / a_dec)


def rest_to_rest(T, d, v_min, v_max, a_min, a_max, max_steps=200000):
    """Run a step target d from rest at 0; return (arrival step, positions, velocities, accelerations)."""
    p = NonlinearFilterPlanner(T, v_min, v_max, a_min, a_max)
    p.reset(0.0)
    xs, vs, as_ = [0.0], [0.0], []
    arrival = None
    for k in range(1, max_steps):
        x, v, a, *_ = p.step_values(d)
        xs.append(x[0]); vs.append(v[0]); as_.append(a[0])
        at = abs(x[0] - d) <= ARRIVE * max(1.0, abs(d)) and abs(v[0]) <= ARRIVE
        if at and arrival is None:
            arrival = k
        if not at:
            arrival = None
        if arrival is not None and k >= arrival + 5:
            break
    return arrival, np.array(xs), np.array(vs), np.array(as_)


def within(values, lo, hi):
    return bool(np.all(values <= hi + REL * abs(hi)) and np.all(values >= lo - REL * abs(lo)))


# ------------------------------------------------------------------ the law itself
def seed_law(T, U, e, edot):
    """Literal seed/Zanasi law v = -U sat(sigma) in W-normalised coordinates (symmetric U)."""
    z = (e / T + edot / 2.0) / (T * U)
    zd = edot / (T * U)
    m = math.floor((1.0 + math.sqrt(1.0 + 8.0 * abs(z))) / 2.0)
    sgn = (z > 0) - (z < 0)
    sigma = zd + z / m + (m - 1) / 2.0 * sgn
    return -U * max(-1.0, min(1.0, sigma))


@settings(deadline=None, max_examples=300)
@given(T=periods, U=acc_bound, e=st.floats(-2.0, 2.0), edot=st.floats(-1.0, 1.0))
def test_symmetric_law_equals_seed_sat_sigma(T, U, e, edot):
    # without an active velocity bound, the generalised law is exactly -U sat(sigma)
    big = 1e6
    acc, lo, hi = filter_acceleration(T, e, edot, 0.0, 0.0, 0.0, -big, big, -U, U)
    assert acc == pytest.approx(seed_law(T, U, e, edot), rel=1e-9, abs=1e-9 * U)


@settings(deadline=None, max_examples=200)
@given(T=periods, vmin=vel_bound, vmax=vel_bound, amin=acc_bound, amax=acc_bound,
       x=st.floats(-1, 1), v=st.floats(-0.6, 0.6), xd=st.floats(-1, 1), vd=st.floats(-0.6, 0.6),
       ad=st.floats(-6, 6))
def test_fast_step_equals_reference_function(T, vmin, vmax, amin, amax, x, v, xd, vd, ad):
    p = NonlinearFilterPlanner(T, -vmin, vmax, -amin, amax)
    p.reset(x, v)
    s = p.step(xd, vd, ad)
    acc, lo, hi = filter_acceleration(T, x, v, xd, vd, ad, -vmin, vmax, -amin, amax)
    assert s.acceleration[0] == acc                     # bit-identical to the readable version
    assert lo <= s.acceleration[0] <= hi


def test_step_convention_returns_next_state_and_held_acceleration():
    T = 0.01
    p = NonlinearFilterPlanner(T, -0.2, 0.3, -1.0, 2.0)
    p.reset(0.1, 0.05)
    s = p.step(0.5)
    assert isinstance(s, PlannedSample)
    a = s.acceleration[0]
    assert a == pytest.approx(2.0)                   # accelerating side bound (up move)
    assert s.position[0] == pytest.approx(0.1 + T * 0.05 + 0.5 * T * T * a, abs=1e-15)
    assert s.velocity[0] == pytest.approx(0.05 + T * a, abs=1e-15)
    np.testing.assert_array_equal(s.velocity_min, [-0.2]); np.testing.assert_array_equal(s.velocity_max, [0.3])
    np.testing.assert_array_equal(s.acceleration_min, [-1.0]); np.testing.assert_array_equal(s.acceleration_max, [2.0])
    np.testing.assert_allclose(p.position, s.position); np.testing.assert_allclose(p.velocity, s.velocity)
    s2 = p.step(0.5)
    s.position[0] = -1.0                                 # samples do not share state arrays
    assert s2.position[0] != -1.0 and p.position[0] == s2.position[0]
    with pytest.raises(ValueError):                      # shared bound arrays are read-only
        s2.velocity_max[0] = 5.0
    assert s2.velocity.dtype == np.float64 and s2.acceleration_min.shape == (1,)


def test_reset_at_rest_on_target_stays_put():
    p = NonlinearFilterPlanner(0.01, -0.2, 0.2, -1.0, 1.0)
    p.reset(0.3)
    for _ in range(10):
        s = p.step(0.3)
        assert s.position[0] == 0.3 and s.velocity[0] == 0.0 and s.acceleration[0] == 0.0


# ------------------------------------------------------------------ (b) symmetric: exactly N_min
@settings(deadline=None, max_examples=150)
@given(T=periods, v=vel_bound, a=acc_bound, d=st.floats(1e-4, 0.5), sign=st.sampled_from([-1.0, 1.0]))
def test_symmetric_rest_to_rest_arrives_in_discrete_minimum(T, v, a, d, sign):
    assume(d / v < 6.0)
    k, xs, vs, as_ = rest_to_rest(T, sign * d, -v, v, -a, a)
    assert k == n_min_symmetric(d, v, a, T)
    assert within(vs, -v, v) and within(as_, -a, a)


@pytest.mark.parametrize("j", [1, 2, 3, 7, 20])
def test_vertex_distances_exact(j):
    # distances on the vertices |z| = j(j-1)/2 (and j^2 / 4 products) are where floor() is fragile
    T, a = 0.01, 1.0
    for d in (a * T * T * j * (j - 1) / 2.0, a * T * T * (j * j // 4), a * T * T * j * j):
        if d == 0.0:
            continue
        k, *_ = rest_to_rest(T, d, -100.0, 100.0, -a, a)
        assert k == n_min_symmetric(d, 100.0, a, T)


# ------------------------------------------------------------------ (c) asymmetric bounds
@settings(deadline=None, max_examples=200)
@given(T=periods, vmin=vel_bound, vmax=vel_bound, amin=acc_bound, amax=acc_bound,
       d=st.floats(1e-4, 0.5), sign=st.sampled_from([-1.0, 1.0]))
def test_asymmetric_rest_to_rest_near_continuous_optimum(T, vmin, vmax, amin, amax, d, sign):
    assume(d / min(vmin, vmax) < 6.0)
    D = sign * d
    k, xs, vs, as_ = rest_to_rest(T, D, -vmin, vmax, -amin, amax)
    ts = t_star(d, vmax, amax, amin) if D > 0 else t_star(d, vmin, amin, amax)
    assert k is not None
    assert k <= math.ceil(ts / T - 1e-9) + 1            # the target (+1); the issue allows +2
    assert k * T >= ts - 1e-9                          # cannot beat the continuous optimum
    assert within(vs, -vmin, vmax) and within(as_, -amin, amax)
    # (d) no overshoot and monotone progress
    if D > 0:
        assert xs.max() <= D * (1 + REL) and np.all(np.diff(xs) >= -REL * d)
    else:
        assert xs.min() >= D * (1 + REL) and np.all(np.diff(xs) <= REL * d)


def lp_feasible(N, T, D, vmin, vmax, amin, amax):
    """Is there a ZOH input sequence u_0..u_{N-1} in [amin, amax] reaching (D, 0) from rest in N steps
    with every sampled velocity in [vmin, vmax]?  (Linear program; positions/velocities are linear in u.)"""
    linprog = pytest.importorskip("scipy.optimize").linprog
    k = np.arange(N)
    a_eq = np.vstack([T * np.ones(N), T * T * (N - k - 0.5)])
    low = np.tril(np.ones((N, N))) * T
    res = linprog(np.zeros(N), A_ub=np.vstack([low, -low]),
                  b_ub=np.concatenate([np.full(N, vmax), np.full(N, -vmin)]),
                  A_eq=a_eq, b_eq=[0.0, D], bounds=[(amin, amax)] * N, method="highs")
    return res.status == 0


@settings(deadline=None, max_examples=15)
@given(vmin=vel_bound, vmax=vel_bound, amin=acc_bound, amax=acc_bound, d=st.floats(1e-3, 0.4),
       sign=st.sampled_from([-1.0, 1.0]))
def test_asymmetric_arrival_equals_discrete_minimum_by_linear_programming(vmin, vmax, amin, amax, d, sign):
    # oracle: the exact discrete-time minimum N is the smallest N whose LP is feasible
    T, D = 0.01, sign * d
    k, *_ = rest_to_rest(T, D, -vmin, vmax, -amin, amax)
    assert lp_feasible(k, T, D, -vmin, vmax, -amin, amax)
    assert not lp_feasible(k - 1, T, D, -vmin, vmax, -amin, amax)   # feasibility is monotone in N


def test_asymmetric_beats_conservative_min_bound_planner():
    # a planner using min(|a_min|, a_max) both ways needs ceil(T*(a_small)/T) steps: we need far fewer
    T, d = 0.01, 0.05
    k, *_ = rest_to_rest(T, d, -1.0, 1.0, -0.5, 4.0)    # accelerate at 4, brake at 0.5
    conservative = math.ceil(t_star(d, 1.0, 0.5, 0.5) / T)
    optimum = t_star(d, 1.0, 4.0, 0.5)
    assert k <= math.ceil(optimum / T) + 1 < conservative


def test_closed_form_t_star_matches_ruckig():
    ruckig = pytest.importorskip("ruckig")
    rng = np.random.default_rng(3)
    for _ in range(20):
        vmax, vmin = rng.uniform(0.05, 0.5, 2)
        amax, amin = rng.uniform(0.2, 5.0, 2)
        d = rng.uniform(1e-3, 1.0) * rng.choice([-1.0, 1.0])
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [d]
        inp.max_velocity, inp.min_velocity = [vmax], [-vmin]
        inp.max_acceleration, inp.min_acceleration = [amax], [-amin]
        traj = ruckig.Trajectory(1)
        ruckig.Ruckig(1).calculate(inp, traj)
        ts = t_star(d, vmax, amax, amin) if d > 0 else t_star(-d, vmin, amin, amax)
        assert traj.duration == pytest.approx(ts, rel=1e-9)


# ------------------------------------------------------------------ (a) bounds never exceeded
reference_step = st.tuples(st.floats(-2.0, 2.0), st.floats(-1.0, 1.0), st.floats(-8.0, 8.0),
                           st.integers(1, 60))


@settings(deadline=None, max_examples=300)
@given(T=periods, vmin=vel_bound, vmax=vel_bound, amin=acc_bound, amax=acc_bound,
       x0=st.floats(-1, 1), v0=st.floats(-0.5, 0.5), refs=st.lists(reference_step, min_size=1, max_size=8),
       shrink=st.floats(0.05, 1.0), shrink_at=st.integers(0, 200))
def test_bounds_never_exceeded_for_any_reference(T, vmin, vmax, amin, amax, x0, v0, refs, shrink, shrink_at):
    v0 = min(max(v0, -vmin), vmax)
    p = NonlinearFilterPlanner(T, -vmin, vmax, -amin, amax)
    p.reset(x0, v0)
    lim = (-vmin, vmax, -amin, amax)
    vel = v0
    k = 0
    for xd, vd, ad, hold in refs:                      # references may violate every bound
        for _ in range(hold):
            if k == shrink_at:                         # time-varying bounds, possibly below |v|
                lim = (-vmin * shrink, vmax * shrink, -amin, amax)
                p.set_limits(*lim)
            x, v, a, vlo, vhi, alo, ahi = p.step_values(xd, vd, ad)
            assert (vlo[0], vhi[0], alo[0], ahi[0]) == lim
            assert within(np.array(a), lim[2], lim[3])
            if lim[0] <= vel <= lim[1]:
                assert within(np.array(v), lim[0], lim[1])
            else:                                       # policy: brake at the acceleration bound
                inside = within(np.array(v), lim[0], lim[1])
                brake = lim[2] if vel > lim[1] else lim[3]
                assert inside or a[0] == brake
            assert math.isfinite(x[0])
            vel = v[0]
            k += 1


# ------------------------------------------------------------------ (e) moving feasible reference
def zoh_reference(T, n, acc_seq, v_lim):
    """x_d, ẋ_d, ẍ_d with ẍ_d piecewise constant per period (ZOH-consistent), |ẋ_d| <= v_lim."""
    x, v = [0.0], [0.0]
    acc = []
    for k in range(n):
        a = acc_seq[k]
        if abs(v[-1] + T * a) > v_lim:
            a = 0.0
        acc.append(a)
        x.append(x[-1] + T * v[-1] + 0.5 * T * T * a)
        v.append(v[-1] + T * a)
    return np.array(x[:-1]), np.array(v[:-1]), np.array(acc)


@settings(deadline=None, max_examples=40)
@given(T=periods, seed=st.integers(0, 10_000), x0=st.floats(-0.2, 0.2), v0=st.floats(-0.1, 0.1))
def test_feasible_piecewise_constant_acceleration_reference_tracked_exactly(T, seed, x0, v0):
    rng = np.random.default_rng(seed)
    vmax, amax = 0.3, 2.0
    n = 1500
    seg = np.repeat(rng.uniform(-0.5 * amax, 0.5 * amax, n // 50 + 1), 50)[:n]
    xd, vd, ad = zoh_reference(T, n, seg, 0.5 * vmax)
    p = NonlinearFilterPlanner(T, -vmax, vmax, -amax, amax)
    p.reset(x0, v0)
    err = []
    for k in range(n - 1):
        x, v, a, *_ = p.step_values(float(xd[k]), float(vd[k]), float(ad[k]))
        err.append(max(abs(x[0] - xd[k + 1]), abs(v[0] - vd[k + 1])))
    err = np.array(err)
    converged = np.nonzero(err > 1e-9)[0]
    first_exact = converged[-1] + 1 if converged.size else 0
    assert first_exact < n // 2                         # finitely many steps, then exact forever


def test_smooth_sinusoid_reference_tracked_to_1e_9():
    # x_d = A sin(w t) with exact ẋ_d, ẍ_d; ZOH model error per step <= T³ A w³ / 6 = 1.3e-10 here
    T, A, w = 0.001, 0.1, 2.0
    p = NonlinearFilterPlanner(T, -0.3, 0.3, -1.0, 1.0)
    p.reset(0.05, 0.0)
    t = np.arange(0, 6.0, T)
    errs = []
    for k in range(len(t) - 1):
        x, v, a, *_ = p.step_values(A * math.sin(w * t[k]), A * w * math.cos(w * t[k]),
                                    -A * w * w * math.sin(w * t[k]))
        errs.append(abs(x[0] - A * math.sin(w * t[k + 1])))
    errs = np.array(errs)
    late = errs[int(2.0 / T):]
    assert late.max() <= 1e-9
    assert errs[:10].max() > 1e-3                      # it really started off the reference


# ------------------------------------------------------------------ (f) infeasible reference (seed Case 1)
def test_case1_infeasible_peak_followed_at_bound_then_converged():
    T, vmax, amax = 0.01, 0.20, 1.0
    tau, vpeak = 4.0, 0.23
    p = NonlinearFilterPlanner(T, -vmax, vmax, -amax, amax)
    p.reset(0.0)
    t = np.arange(0.0, 8.0, T)
    def ref(tt):                                        # ẋ_d = vpeak sin²(π t/τ) on [0, τ], then rest
        if tt >= tau:
            return vpeak * tau / 2, 0.0, 0.0
        s = math.pi / tau
        return (vpeak * (tt / 2 - math.sin(2 * s * tt) / (4 * s)),
                vpeak * math.sin(s * tt) ** 2, vpeak * s * math.sin(2 * s * tt))
    xs, vs, vds = [], [], []
    for tt in t:
        xd, vd, ad = ref(tt)
        x, v, a, *_ = p.step_values(xd, vd, ad)
        xs.append(x[0]); vs.append(v[0]); vds.append(vd)
    xs, vs, vds = np.array(xs), np.array(vs), np.array(vds)
    assert vs.max() <= vmax * (1 + REL)
    at_bound = np.abs(vs - vmax) <= 1e-12
    assert np.sum(at_bound & (vds > vmax)) > 50         # runs at the bound while x_d is infeasible
    assert np.all(at_bound[(vds > vmax + 0.005)])        # ... all the time x_d is clearly faster
    final = vpeak * tau / 2
    off = np.nonzero(np.abs(xs - final) > 1e-9)[0]
    assert off[-1] * T < tau + 1.0                      # converged exactly, finitely soon after
    assert xs.max() <= final * (1 + REL)                # no overshoot of the final set-point


# ------------------------------------------------------------------ input validation
@pytest.mark.parametrize("args", [
    (0.0, -1, 1, -1, 1), (-0.01, -1, 1, -1, 1), (float("nan"), -1, 1, -1, 1),
    (0.01, 0.1, 1, -1, 1), (0.01, -1, -0.1, -1, 1), (0.01, -1, 1, 0.0, 1), (0.01, -1, 1, -1, 0.0),
    (0.01, -1, float("inf"), -1, 1), (0.01, [-1, -1], [1, 1, 1], -1, 1),
])
def test_invalid_construction_raises(args):
    with pytest.raises(ValueError):
        NonlinearFilterPlanner(*args)


def test_invalid_runtime_inputs_raise_and_keep_state():
    p = NonlinearFilterPlanner(0.01, [-1, -1], [1, 1], [-2, -2], [2, 2])
    p.reset([0.0, 0.1])
    for bad in ([float("nan"), 0.0], [0.0], [0.0, 0.0, 0.0], float("inf"), [[0.0, 0.0]]):
        with pytest.raises(ValueError):
            p.step(bad)
    with pytest.raises(ValueError):
        p.step([0.0, 0.0], [float("nan"), 0.0])
    with pytest.raises(ValueError):
        p.reset([0.0, 1.0, 2.0])
    with pytest.raises(ValueError):
        p.set_limits(v_max=[1.0, -1.0])
    np.testing.assert_array_equal(p.limits[1], [1.0, 1.0])   # old limits kept
    np.testing.assert_array_equal(p.position, [0.0, 0.1])
    s = p.step(np.array([0.2, 0.2]))
    assert s.position.shape == (2,)
