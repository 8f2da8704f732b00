"""The compiled planner law (numba) against the Python law: the same bits, the same errors.

The oracle tests of tests/unit/test_planner.py run on the default backend ("auto" = compiled); these
tests pin that the compiled transcription (ehm/planning/filter_kernel.py) and the Python reference agree
exactly on random asymmetric, time-varying bounds and moving references, and that every input the
compiled step does not take falls back to the Python law with its documented behaviour.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm import jit
from ehm.planning import FlowBudget, NonlinearFilterPlanner, PlannerParams

periods = st.sampled_from([0.001, 0.005, 0.01, 0.02])
pos_bound = st.floats(0.02, 0.6)
neg_bound = st.floats(-0.6, -0.02)
acc_pos = st.floats(0.1, 8.0)
acc_neg = st.floats(-8.0, -0.1)


def _pair(T, n, vmin, vmax, amin, amax):
    py = NonlinearFilterPlanner(T, vmin, vmax, amin, amax, n_axes=n, backend="python")
    nb = NonlinearFilterPlanner(T, vmin, vmax, amin, amax, n_axes=n, backend="numba")
    assert (py.backend, nb.backend) == ("python", "numba")
    return py, nb


def _same_sample(a, b):
    for f in ("position", "velocity", "acceleration", "velocity_min", "velocity_max", "acceleration_min",
              "acceleration_max"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


def test_numba_is_installed():
    assert jit.numba_available(), jit.numba_import_error()


@given(T=periods, n=st.integers(1, 4), data=st.data())
@settings(deadline=None, max_examples=60)
def test_same_bits_on_random_bounds_references_and_limit_changes(T, n, data):
    lims = [data.draw(st.lists(s, min_size=n, max_size=n)) for s in (neg_bound, pos_bound, acc_neg, acc_pos)]
    py, nb = _pair(T, n, *lims)
    x0 = data.draw(st.lists(st.floats(-0.5, 0.5), min_size=n, max_size=n))
    v0 = data.draw(st.lists(st.floats(-0.8, 0.8), min_size=n, max_size=n))  # may lie outside the bounds
    py.reset(x0, v0)
    nb.reset(x0, v0)
    moving = data.draw(st.booleans())
    targets = data.draw(st.lists(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n), min_size=1, max_size=6))
    k = 0
    for tgt in targets:
        for _ in range(data.draw(st.integers(1, 60))):
            k += 1
            if moving:  # x_d, ẋ_d, ẍ_d of a sine (possibly infeasible)
                w = 2.0 + 0.5 * k * T
                xd = [t * math.sin(w * k * T) for t in tgt]
                vd = [t * w * math.cos(w * k * T) for t in tgt]
                ad = [-t * w * w * math.sin(w * k * T) for t in tgt]
                a, b = py.step_values(xd, vd, ad), nb.step_values(np.array(xd), tuple(vd), ad)
            elif k % 2:
                a, b = py.step_values(tgt), nb.step_values(tgt)
            else:
                sa, sb = py.step(tgt), nb.step(np.array(tgt))
                _same_sample(sa, sb)
                a = b = None
            if a is not None:
                assert [list(v) for v in a] == [list(v) for v in b], k
        if data.draw(st.booleans()):  # time-varying bounds, possibly below the current velocity
            new = [data.draw(st.lists(s, min_size=n, max_size=n)) for s in (neg_bound, pos_bound, acc_neg, acc_pos)]
            py.set_limits(*new)
            nb.set_limits(*new)
    assert np.array_equal(py.position, nb.position) and np.array_equal(py.velocity, nb.velocity)


def test_inputs_the_compiled_step_does_not_take_fall_back_to_the_python_law():
    py, nb = _pair(0.01, 3, -0.2, 0.2, -1.0, 1.5)
    for args in ((0.3,), ([1, 0, -1],), ([0.1, 0.2, 0.3], 0.05), ([0.1, 0.2, 0.3], [0.0, 0.0, 0.0], 1),
                 (np.array([0.1, 0.2, 0.3], dtype=np.float32),), (np.array([0.4, 0.5, 0.6])[::-1],),
                 ((np.float64(0.2), 0.1, 0.0),)):
        for _ in range(5):
            assert [list(v) for v in py.step_values(*args)] == [list(v) for v in nb.step_values(*args)], args
    for bad in ([0.1, 0.2], [0.1, math.nan, 0.2], [0.1, math.inf, 0.0], "abc", [None, 1.0, 2.0], [[1.0]] * 3):
        for p in (py, nb):
            with pytest.raises(ValueError):
                p.step_values(bad)
    with pytest.raises(ValueError):
        nb.step([0.0, 0.0, 0.0], [0.0, math.nan, 0.0])
    assert np.array_equal(py.position, nb.position)  # rejected inputs changed nothing


def test_extreme_normalised_distances_run_the_python_law():
    """|z| = |error| / (T² U) beyond int64 for m: the compiled step declines, the Python law (exact
    integers) answers, and both backends still agree."""
    py, nb = _pair(1e-6, 1, -1e3, 1e3, -1e-9, 1e-9)
    for p in (py, nb):
        p.reset([0.0])
    for _ in range(3):
        assert py.step_values([1e12]) == nb.step_values([1e12])


def test_backend_selection_and_validation(monkeypatch):
    fb = FlowBudget(1e-3, [1e-3, 1e-3], [5e-4, 5e-4])
    assert NonlinearFilterPlanner(0.01, -0.2, 0.2, -1, 1, n_axes=2).backend == "numba"
    assert NonlinearFilterPlanner(0.01, -0.2, 0.2, -1, 1, n_axes=2, flow_budget=fb).backend == "python"
    assert NonlinearFilterPlanner(0.01, -0.2, 0.2, -1, 1, n_axes=2, synchronised=True).backend == "python"
    with pytest.raises(ValueError, match="coupled or synchronised"):
        NonlinearFilterPlanner(0.01, -0.2, 0.2, -1, 1, n_axes=2, flow_budget=fb, backend="numba")
    with pytest.raises(ValueError, match="backend"):
        NonlinearFilterPlanner(0.01, -0.2, 0.2, -1, 1, backend="cuda")
    with pytest.raises(ValueError, match="backend"):
        PlannerParams(0.01, (-0.2,), (0.2,), (-1.0,), (1.0,), backend="fast").validate()
    params = PlannerParams(0.01, (-0.2,), (0.2,), (-1.0,), (1.0,), backend="python")
    assert NonlinearFilterPlanner.from_params(params).backend == "python"
    monkeypatch.setattr(jit, "_numba", (None, ImportError("no numba here")))
    assert NonlinearFilterPlanner(0.01, -0.2, 0.2, -1, 1).backend == "python"
    with pytest.raises(RuntimeError, match="no numba here"):
        NonlinearFilterPlanner(0.01, -0.2, 0.2, -1, 1, backend="numba")
