"""Piecewise-polynomial interpolation of timed points (ehm.command.spline) against its defining conditions."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm.command.spline import PiecewisePolynomial

def _knots(m, n, seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.2, 2.0, m))
    return t, rng.uniform(-1, 1, (m, n)), rng.uniform(-1, 1, (m, n)), rng.uniform(-1, 1, (m, n))


@pytest.mark.parametrize("kind", ["linear", "cubic", "quintic"])
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(2, 6))
@settings(max_examples=30, deadline=None)
def test_spline_meets_the_knots(kind, seed, m):
    """Positions (all kinds), velocities (cubic, quintic) and accelerations (quintic) equal the knots'
    at both ends of every segment."""
    t, p, v, a = _knots(m, 3, seed)
    s = PiecewisePolynomial(t, p, v if kind != "linear" else None, a if kind == "quintic" else None, kind)
    for k in range(m - 1):
        T = t[k + 1] - t[k]
        c = s.coefficients[k]
        ends = [np.polynomial.polynomial.polyval(tau, c) for tau in (0.0, T)]
        np.testing.assert_allclose(ends[0], p[k], atol=1e-12)
        np.testing.assert_allclose(ends[1], p[k + 1], atol=1e-10)
        dc = np.polynomial.polynomial.polyder(c)
        if kind == "linear":
            np.testing.assert_allclose(s.evaluate(t[k] + 0.5 * T)[1], (p[k + 1] - p[k]) / T, atol=1e-12)
            continue
        np.testing.assert_allclose(np.polynomial.polynomial.polyval(0.0, dc), v[k], atol=1e-12)
        np.testing.assert_allclose(np.polynomial.polynomial.polyval(T, dc), v[k + 1], atol=1e-9)
        if kind == "quintic":
            ddc = np.polynomial.polynomial.polyder(dc)
            np.testing.assert_allclose(np.polynomial.polynomial.polyval(0.0, ddc), a[k], atol=1e-10)
            np.testing.assert_allclose(np.polynomial.polynomial.polyval(T, ddc), a[k + 1], atol=1e-8)


@pytest.mark.parametrize("kind", ["linear", "cubic", "quintic"])
@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=30, deadline=None)
def test_exact_ranges_bound_a_dense_sampling_and_are_attained(kind, seed):
    """position_range / velocity_range contain every densely sampled value and are reached (to the
    sampling resolution): they are the true extremes, not an estimate."""
    t, p, v, a = _knots(4, 2, seed)
    s = PiecewisePolynomial(t, p, v if kind != "linear" else None, a if kind == "quintic" else None, kind)
    for k in range(3):
        c = s.coefficients[k]
        taus = np.linspace(0.0, t[k + 1] - t[k], 4001)
        P = np.polynomial.polynomial.polyval(taus, c).T          # (samples, axes), both ends included
        V = np.polynomial.polynomial.polyval(taus, np.polynomial.polynomial.polyder(c)).T
        lo, hi = s.position_range(k)
        assert np.all(P >= lo - 1e-12) and np.all(P <= hi + 1e-12)
        np.testing.assert_allclose(P.min(0), lo, atol=1e-6)
        np.testing.assert_allclose(P.max(0), hi, atol=1e-6)
        vlo, vhi = s.velocity_range(k)
        assert np.all(V >= vlo - 1e-12) and np.all(V <= vhi + 1e-12)
        np.testing.assert_allclose(V.min(0), vlo, atol=1e-4)
        np.testing.assert_allclose(V.max(0), vhi, atol=1e-4)


def test_velocity_is_the_derivative_of_position():
    t, p, v, a = _knots(4, 3, 7)
    s = PiecewisePolynomial(t, p, v, a, "quintic")
    h = 1e-6
    for x in np.linspace(t[0] + 0.01, t[-1] - 0.01, 37):
        p0, v0, a0 = s.evaluate(x)
        np.testing.assert_allclose((s.evaluate(x + h)[0] - s.evaluate(x - h)[0]) / (2 * h), v0, atol=1e-6)
        np.testing.assert_allclose((s.evaluate(x + h)[1] - s.evaluate(x - h)[1]) / (2 * h), a0, atol=1e-5)


def test_rests_before_the_first_and_after_the_last_knot():
    s = PiecewisePolynomial([1.0, 2.0], [[0.0], [1.0]], [[0.0], [0.0]], None, "cubic")
    for x, want in ((0.0, 0.0), (5.0, 1.0)):
        pos, vel, acc = s.evaluate(x)
        assert pos[0] == want and vel[0] == 0.0 and acc[0] == 0.0
    assert PiecewisePolynomial([0.0], [[0.3, 0.4]]).evaluate(2.0)[0].tolist() == [0.3, 0.4]


@pytest.mark.parametrize("args, match", [
    (([0.0, 1.0], [[0.0], [np.nan]]), "positions must be finite"),
    (([0.0, 0.0], [[0.0], [1.0]]), "strictly increasing"),
    (([0.0, 1.0], [[0.0, 1.0]]), "shape"),
    (([0.0, 1.0], [[0.0], [1.0]], None, None, "cubic"), "needs velocities"),
    (([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.0]], None, "quintic"), "needs accelerations"),
    (([0.0, 1.0], [[0.0], [1.0]], None, None, "spline"), "kind"),
])
def test_bad_input_is_refused(args, match):
    with pytest.raises(ValueError, match=match):
        PiecewisePolynomial(*args)
