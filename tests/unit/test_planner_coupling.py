"""Pump-flow coupling and synchronised multi-axis moves of the planner (oracle tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from ehm.config import ConfigError, from_mapping
from ehm.planning import FlowBudget, NonlinearFilterPlanner, PlannerParams

REL = 1e-12
T = 0.01

vel3 = st.lists(st.floats(0.05, 0.4), min_size=3, max_size=3)
acc3 = st.lists(st.floats(0.3, 4.0), min_size=3, max_size=3)
area3 = st.lists(st.floats(1e-3, 2e-2), min_size=3, max_size=3)
targets3 = st.lists(st.tuples(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3), st.integers(5, 150)),
                    min_size=1, max_size=5)


# ------------------------------------------------------------------ flow budget
@settings(deadline=None, max_examples=60)
@given(vmin=vel3, vmax=vel3, amin=acc3, amax=acc3, head=area3, ratio=st.floats(0.3, 0.95),
       qfrac=st.floats(0.05, 1.0), targets=targets3)
def test_pump_flow_never_exceeded(vmin, vmax, amin, amax, head, ratio, qfrac, targets):
    rod = [ratio * a for a in head]
    budget_all = sum(h * v for h, v in zip(head, vmax))
    q = qfrac * budget_all
    fb = FlowBudget(q, head, rod)
    p = NonlinearFilterPlanner(T, [-v for v in vmin], vmax, [-a for a in amin], amax, flow_budget=fb)
    p.reset([0.0, 0.0, 0.0])
    for tgt, hold in targets:
        for _ in range(hold):
            x, v, a, vlo, vhi, alo, ahi = p.step_values(tgt)
            assert fb.flow(v) <= q * (1 + 1e-12)
            for i in range(3):
                assert -amin[i] * (1 + REL) <= a[i] <= amax[i] * (1 + REL)
                assert -vmin[i] * (1 + REL) <= v[i] <= vmax[i] * (1 + REL)
                assert vlo[i] - 1e-15 <= v[i] <= vhi[i] + 1e-15   # inside the reported bounds in force


def flow_of(head, rod, v):
    return sum(h * x if x > 0 else -r * x for h, r, x in zip(head, rod, v))


@settings(deadline=None, max_examples=30)
@given(vmin=vel3, vmax=vel3, amin=acc3, amax=acc3, head=area3, targets=targets3)
def test_ample_flow_equals_independent_planning(vmin, vmax, amin, amax, head, targets):
    rod = [0.5 * a for a in head]
    q = 1.0001 * sum(h * max(lo, hi) for h, lo, hi in zip(head, vmin, vmax))   # never binding
    args = (T, [-v for v in vmin], vmax, [-a for a in amin], amax)
    coupled = NonlinearFilterPlanner(*args, flow_budget=FlowBudget(q, head, rod))
    free = NonlinearFilterPlanner(*args)
    for tgt, hold in targets:
        for _ in range(hold):
            assert coupled.step_values(tgt) == free.step_values(tgt)


def test_allocation_shares_in_proportion_to_demand():
    fb = FlowBudget(1.0, [1.0, 2.0, 1.0], [0.5, 1.0, 0.5])
    desired = [0.4, 0.3, -0.6]                          # demand 0.4 + 0.6 + 0.3 = 1.3
    new, active = fb.allocate(desired, [-1.0] * 3, [1.0] * 3)
    assert active
    assert fb.flow(new) == pytest.approx(1.0)
    np.testing.assert_allclose(np.array(new) / np.array(desired), 1.0 / 1.3)


def test_allocation_axis_that_cannot_slow_down_keeps_its_flow():
    fb = FlowBudget(1.0, [1.0, 1.0], [1.0, 1.0])
    # axis 0 can slow only to 0.7 this step: it keeps 0.7, axis 1 gets the remaining 0.3
    new, active = fb.allocate([0.8, 0.8], [0.7, -1.0], [1.0, 1.0])
    assert active and new[0] == pytest.approx(0.7) and new[1] == pytest.approx(0.3)
    assert fb.flow(new) == pytest.approx(1.0)


def test_limited_flow_still_arrives_without_overshoot():
    head, rod = [0.01, 0.005, 0.002], [0.006, 0.003, 0.001]
    fb = FlowBudget(1e-3, head, rod)
    p = NonlinearFilterPlanner(T, -0.3, 0.3, -1.0, 1.0, n_axes=3, flow_budget=fb)
    p.reset([0.0, 0.0, 0.0])
    target = [0.4, -0.3, 0.5]
    xs = []
    for _ in range(2000):
        x, v, *_ = p.step_values(target)
        xs.append(x)
        assert fb.flow(v) <= 1e-3 * (1 + 1e-12)
    xs = np.array(xs)
    np.testing.assert_allclose(xs[-1], target, atol=1e-9)
    assert np.all(xs * np.sign(target) <= np.abs(target) * (1 + REL))   # no overshoot


def test_flow_budget_rejects_bad_values():
    for args in ((0.0, [1.0], [1.0]), (float("nan"), [1.0], [1.0]), (1.0, [1.0, 1.0], [1.0]),
                 (1.0, [-1.0], [1.0]), (1.0, [1.0], [float("inf")])):
        with pytest.raises(ValueError):
            FlowBudget(*args)
    with pytest.raises(ValueError):
        NonlinearFilterPlanner(T, -1, 1, -1, 1, n_axes=2, flow_budget=FlowBudget(1.0, [1.0], [1.0]))


# ------------------------------------------------------------------ synchronised moves
def run_sync(planner, target, steps):
    xs, vs, acc, bounds = [], [], [], []
    for _ in range(steps):
        x, v, a, vlo, vhi, alo, ahi = planner.step_values(target)
        xs.append(x); vs.append(v); acc.append(a); bounds.append((vlo, vhi, alo, ahi))
    return np.array(xs), np.array(vs), np.array(acc)


def arrival(xs, target, tol=1e-9):
    off = np.nonzero(np.abs(xs - np.asarray(target)) > tol)[0]
    return off[-1] + 1 if off.size else 0


@settings(deadline=None, max_examples=40)
@given(vmin=vel3, vmax=vel3, amin=acc3, amax=acc3, start=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
       target=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
@example(vmin=[0.25, 0.25, 0.25], vmax=[0.25, 0.25, 0.25], amin=[1.0, 1.0, 0.3125], amax=[1.0, 1.0, 0.5],
         start=[0.0, 0.0, 0.09375], target=[0.0, 1e-05, 0.5])   # a 1e-5 m axis beside a 0.4 m one
def test_synchronised_move_is_straight_and_arrives_together(vmin, vmax, amin, amax, start, target):
    lims = ([-v for v in vmin], vmax, [-a for a in amin], amax)
    p = NonlinearFilterPlanner(T, *lims, synchronised=True)
    p.reset(start)
    span = float(np.max(np.abs(np.subtract(target, start))))
    steps = int((span / min(vmin + vmax) + 2 * max(vmin + vmax) / min(amin + amax)) / T) + 50
    xs, vs, acc = run_sync(p, target, steps)
    # arrival of each axis at the same fraction of its own move (1e-9 of the longest move): on a straight
    # line an axis moving 1e-5 m is within 1e-9 m of its target long before the longest one is
    d_abs = np.abs(np.subtract(target, start))
    per_axis = [arrival(xs[:, [i]], [target[i]], tol=1e-9 * d_abs[i] / span) if span > 0 else 0 for i in range(3)]
    moving = [k for i, k in enumerate(per_axis) if d_abs[i] > 1e-6]
    if moving:
        assert max(moving) - min(moving) <= 1                      # arrive together
    np.testing.assert_allclose(xs[-1], target, atol=1e-9)
    d = np.asarray(target) - np.asarray(start)
    if np.linalg.norm(d) > 0:
        u = d / np.linalg.norm(d)
        rel = xs - np.asarray(start)
        dev = rel - np.outer(rel @ u, u)
        assert np.abs(dev).max() <= 1e-6                            # straight line in cylinder space
    for i in range(3):
        assert np.all(vs[:, i] <= vmax[i] * (1 + REL)) and np.all(vs[:, i] >= -vmin[i] * (1 + REL))
        assert np.all(acc[:, i] <= amax[i] * (1 + REL)) and np.all(acc[:, i] >= -amin[i] * (1 + REL))


def test_synchronised_time_set_by_the_slowest_axis():
    # axis 0 has the largest distance and the smallest bounds -> it alone sets the time
    start, target = [0.0, 0.0, 0.0], [0.4, -0.1, 0.05]
    lims = ([-0.1, -0.3, -0.3], [0.1, 0.3, 0.3], [-0.5, -2.0, -2.0], [0.5, 2.0, 2.0])
    sync = NonlinearFilterPlanner(T, *lims, synchronised=True)
    sync.reset(start)
    xs, *_ = run_sync(sync, target, 1000)
    alone = NonlinearFilterPlanner(T, *lims)
    alone.reset(start)
    xi, *_ = run_sync(alone, target, 1000)
    n_sync = arrival(xs, target)
    assert n_sync == arrival(xi[:, [0]], [target[0]])
    assert arrival(xi[:, [1]], [target[1]]) < n_sync           # the other axes were slowed down


def test_synchronised_retarget_off_line_brakes_on_the_old_line_first():
    lims = (-0.2, 0.2, -1.0, 1.0)
    p = NonlinearFilterPlanner(T, *lims, n_axes=2, synchronised=True)
    p.reset([0.0, 0.0])
    xs1, vs1, _ = run_sync(p, [0.5, 0.5], 60)                   # moving along the diagonal
    xs2, vs2, acc2 = run_sync(p, [0.5, -0.2], 800)              # new target off the line
    stop = int(np.nonzero(np.all(vs2 == 0.0, axis=1))[0][0])
    # braking phase stays on the diagonal (x0 == x1), then a straight line to the new target
    np.testing.assert_allclose(xs2[:stop + 1, 0], xs2[:stop + 1, 1], atol=1e-12)
    corner = xs2[stop]
    d = np.array([0.5, -0.2]) - corner
    u = d / np.linalg.norm(d)
    rel = xs2[stop:] - corner
    assert np.abs(rel - np.outer(rel @ u, u)).max() <= 1e-6
    np.testing.assert_allclose(xs2[-1], [0.5, -0.2], atol=1e-9)
    assert np.all(np.abs(vs2) <= 0.2 * (1 + REL)) and np.all(np.abs(acc2) <= 1.0 * (1 + REL))


def test_synchronised_with_pump_flow_respects_budget():
    head, rod = [0.01, 0.005, 0.002], [0.006, 0.003, 0.001]
    fb = FlowBudget(1e-3, head, rod)
    p = NonlinearFilterPlanner(T, -0.3, 0.3, -1.0, 1.0, n_axes=3, flow_budget=fb, synchronised=True)
    p.reset([0.0, 0.0, 0.0])
    xs, vs, _ = run_sync(p, [0.4, -0.3, 0.5], 1500)
    assert max(fb.flow(v) for v in vs) <= 1e-3 * (1 + 1e-12)
    np.testing.assert_allclose(xs[-1], [0.4, -0.3, 0.5], atol=1e-9)


# ------------------------------------------------------------------ params / factory
GOOD = {"period": 0.01, "v_min": [-0.2, -0.2], "v_max": [0.2, 0.25], "a_min": [-1.0, -1.5],
        "a_max": [1.0, 2.0]}


def test_params_from_mapping_and_factory():
    params = from_mapping(PlannerParams, GOOD)
    p = NonlinearFilterPlanner.from_params(params)
    assert p.n_axes == 2 and p.flow_budget is None and not p.synchronised
    np.testing.assert_array_equal(p.limits[3], [1.0, 2.0])
    full = dict(GOOD, synchronised=True, pump_flow_max=1e-3, head_area=[0.01, 0.02], rod_area=[0.005, 0.01])
    q = NonlinearFilterPlanner.from_params(from_mapping(PlannerParams, full))
    assert q.synchronised and q.flow_budget.pump_flow_max == 1e-3


@pytest.mark.parametrize("change, key", [
    ({"v_min": [0.1, -0.2]}, ""), ({"a_max": [1.0]}, ""), ({"period": 0.0}, ""),
    ({"v_max": [0.2, float("nan")]}, "v_max[1]"), ({"pump_flow_max": 1e-3}, ""),
    ({"bogus": 1}, "bogus"),
])
def test_params_invalid_raise_config_error(change, key):
    with pytest.raises(ConfigError) as info:
        from_mapping(PlannerParams, dict(GOOD, **change))
    if key:
        assert info.value.key == key


def test_params_missing_key():
    bad = dict(GOOD)
    del bad["a_min"]
    with pytest.raises(ConfigError) as info:
        from_mapping(PlannerParams, bad)
    assert info.value.key == "a_min"


def test_synchronised_set_limits_mid_move_stays_straight_and_bounded():
    p = NonlinearFilterPlanner(T, -0.3, 0.3, -1.0, 1.0, n_axes=3, synchronised=True)
    p.reset([0.0, 0.0, 0.0])
    target = [0.3, -0.2, 0.4]
    xs1, vs1, acc1 = run_sync(p, target, 80)                    # cruising at the shared bound
    p.set_limits(v_min=-0.05, v_max=0.05)                       # below the current velocity
    xs2, vs2, acc2 = run_sync(p, target, 3000)
    assert np.all(np.abs(acc2) <= 1.0 * (1 + REL))
    speed = np.abs(vs2).max(axis=1)
    over = speed > 0.05 * (1 + REL)
    if over.any():                                              # brakes monotonically back inside
        last = np.nonzero(over)[0][-1]
        assert np.all(np.diff(speed[:last + 1]) < 0)
    xs = np.vstack([xs1, xs2])
    u = np.asarray(target) / np.linalg.norm(target)
    assert np.abs(xs - np.outer(xs @ u, u)).max() <= 1e-6
    np.testing.assert_allclose(xs[-1], target, atol=1e-9)


def test_bounds_in_force_cover_the_whole_step_when_the_flow_share_shrinks():
    """Found by the property sweep: when a second axis starts, axis 0's flow share shrinks below its
    current velocity; the reported bounds of that step must contain the velocity at both of its ends."""
    from ehm.planning import NonlinearFilterPlanner, PlannerParams

    p = NonlinearFilterPlanner.from_params(PlannerParams(
        period=0.01, v_min=(-0.1, -0.1), v_max=(0.1, 0.1), a_min=(-1.0, -1.0), a_max=(1.0, 1.0),
        pump_flow_max=5e-4, head_area=(5e-3, 3e-3), rod_area=(3.4e-3, 2e-3)))
    p.reset([0.0, 0.0], [0.0, 0.0])
    shrunk = 0
    for i in range(300):
        v_start = p.velocity
        s = p.step([1.0, 0.0] if i < 100 else [1.0, 1.0])
        for v in (v_start, s.velocity):
            assert np.all(v <= s.velocity_max + 1e-12) and np.all(v >= s.velocity_min - 1e-12)
        shrunk += bool(s.velocity[0] < v_start[0] - 1e-9 and i >= 100)
        assert 5e-3 * max(s.velocity[0], 0) + 3e-3 * max(s.velocity[1], 0) <= 5e-4 * (1 + 1e-9)
    assert shrunk > 0, "the scenario must exercise a shrinking share"
