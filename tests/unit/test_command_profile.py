"""ProfileSource and the 7th-order smooth step: closed forms, finite differences, bounds, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm.command import ProfileParams, ProfileSource, Setpoint, make_setpoint_source, smoothstep7
from ehm.command.smoothstep import PEAK_SLOPE
from ehm.config import ConfigError, from_mapping

CASE1 = {"kind": "point_to_point", "stroke": 0.5, "t_start": 0.5, "positions": [0.05, 0.45, 0.05],
         "peak_velocity": 0.23, "dwell": 1.0}
CASE2 = {"kind": "sine", "stroke": 0.5, "t_start": 0.0, "offset": 0.25, "amplitude": 0.1, "period": 2.0,
         "ramp_time": 1.0}


def source(mapping) -> ProfileSource:
    return make_setpoint_source("profile", mapping)


def central_diff(f, t, h):
    return (f(t + h) - f(t - h)) / (2 * h)


# ---------------------------------------------------------------- smooth step

def test_smoothstep_boundary_values_and_peak():
    for order in range(4):
        assert smoothstep7(0.0, order) == 0.0
        assert smoothstep7(1.0, order) == (1.0 if order == 0 else 0.0)
    assert smoothstep7(0.5, 1) == pytest.approx(PEAK_SLOPE, rel=1e-15)
    tau = np.linspace(0, 1, 100001)
    assert np.max(smoothstep7(tau, 1)) == pytest.approx(35 / 16, rel=1e-12)
    assert np.all(np.diff(smoothstep7(tau, 0)) >= 0)  # monotone
    # symmetry s(τ) + s(1 − τ) = 1
    np.testing.assert_allclose(smoothstep7(tau, 0) + smoothstep7(1 - tau, 0), 1.0, atol=1e-14)


@settings(deadline=None, max_examples=40)
@given(st.floats(0.01, 0.99))
def test_smoothstep_derivatives_match_finite_differences(tau):
    h = 1e-6
    for order in range(3):
        fd = central_diff(lambda t: smoothstep7(t, order), tau, h)
        assert fd == pytest.approx(smoothstep7(tau, order + 1), abs=1e-5)


def test_smoothstep_rejects_bad_order():
    with pytest.raises(ValueError, match="order"):
        smoothstep7(0.5, 4)


# ---------------------------------------------------------------- point to point (Case 1)

def test_case1_peak_velocity_is_exact_and_stroke_respected():
    src = source(CASE1)
    t = np.linspace(0.0, src.duration + 1.0, 400001)
    x, v, _, _ = src.evaluate(t)
    assert np.max(np.abs(v)) == pytest.approx(0.23, abs=1e-6)
    assert np.max(np.abs(v)) <= 0.23 + 1e-12
    # at each move's midpoint the velocity is exactly ±0.23
    for t0, T, d in zip(src._t0, src._durations, src._deltas):
        assert float(src.evaluate(t0 + T / 2)[1]) == pytest.approx(math.copysign(0.23, d), abs=1e-12)
    assert x.min() >= 0.05 and x.max() <= 0.45
    assert 0.0 <= x.min() and x.max() <= CASE1["stroke"]


def test_case1_timing_closed_form_and_rest_to_rest():
    src = source(CASE1)
    T = 35.0 * 0.40 / (16.0 * 0.23)
    assert src.duration == pytest.approx(0.5 + T + 1.0 + T, rel=1e-12)
    for t, x_expected in ((0.0, 0.05), (0.5, 0.05), (0.5 + T, 0.45), (0.5 + T + 1.0, 0.45), (src.duration, 0.05),
                          (src.duration + 5.0, 0.05)):
        x, v, a, j = src.evaluate(t)
        assert float(x) == pytest.approx(x_expected, abs=1e-12)
        assert abs(float(v)) < 1e-12 and abs(float(a)) < 1e-12 and abs(float(j)) < 1e-12


@settings(deadline=None, max_examples=30)
@given(st.lists(st.floats(0.0, 0.5), min_size=2, max_size=5), st.floats(0.01, 1.0), st.floats(0.0, 2.0))
def test_point_to_point_bounds_never_crossed(positions, vmax, dwell):
    src = ProfileSource(ProfileParams(kind="point_to_point", stroke=0.5, positions=tuple(positions),
                                      peak_velocity=vmax, dwell=dwell))
    t = np.linspace(-0.5, src.duration + 0.5, 20001)
    x, v, _, _ = src.evaluate(t)
    assert np.all(x >= min(positions)) and np.all(x <= max(positions))
    assert np.all(np.abs(v) <= vmax * (1 + 1e-12))
    assert float(src.evaluate(src.duration)[0]) == pytest.approx(positions[-1], abs=1e-12)


@pytest.mark.parametrize("mapping", [CASE1, CASE2])
def test_derivatives_match_finite_differences(mapping):
    src = source(mapping)
    h = 1e-5
    t = np.linspace(0.0, 7.0, 701) + 0.0123  # off the junction instants
    d = src.evaluate(t)
    plus, minus = src.evaluate(t + h), src.evaluate(t - h)
    for k in range(3):  # x -> v, v -> a, a -> j
        fd = (plus[k] - minus[k]) / (2 * h)
        scale = max(1.0, float(np.max(np.abs(d[k + 1]))))
        np.testing.assert_allclose(fd, d[k + 1], atol=1e-5 * scale)
    assert np.max(np.abs(d[1])) > 0.1  # the window really contains motion


@pytest.mark.parametrize("mapping", [CASE1, CASE2])
def test_c3_continuity_at_junctions(mapping):
    src = source(mapping)
    if mapping["kind"] == "point_to_point":
        junctions = np.concatenate([src._t0, src._t0 + src._durations])
    else:
        junctions = np.array([mapping["t_start"], mapping["t_start"] + mapping["ramp_time"]])
    eps = 1e-9
    for tj in junctions:
        before = np.array(src.evaluate(tj - eps))
        after = np.array(src.evaluate(tj + eps))
        np.testing.assert_allclose(before, after, atol=1e-6)


# ---------------------------------------------------------------- sine (Case 2)

def test_case2_sine_periodic_bounded_and_moving_at_disturbance():
    src = source(CASE2)
    P, A = CASE2["period"], CASE2["amplitude"]
    t_after = np.linspace(1.0, 9.0, 8001)  # ramp finished at t = 1 s
    np.testing.assert_allclose(src.evaluate(t_after + P)[0], src.evaluate(t_after)[0], atol=1e-12)
    x, v, _, _ = src.evaluate(np.linspace(0, 10, 100001))
    assert np.all(x >= 0.25 - A - 1e-12) and np.all(x <= 0.25 + A + 1e-12)
    _, v_after, _, _ = src.evaluate(t_after)
    assert np.max(np.abs(v_after)) == pytest.approx(2 * math.pi * A / P, rel=1e-6)
    assert abs(float(src.evaluate(2.0)[1])) > 0.05  # the 1 kN step at t = 2 s hits during motion
    late = source(dict(CASE2, t_start=0.5))
    x0, v0, a0, j0 = late.evaluate(0.3)  # before t_start: rest at the offset
    assert float(x0) == 0.25 and float(v0) == 0.0 and float(a0) == 0.0 and float(j0) == 0.0


def test_sine_by_peak_velocity():
    m = dict(CASE2)
    del m["period"]
    m["peak_velocity"] = 0.23
    src = source(m)
    _, v, _, _ = src.evaluate(np.linspace(1.0, 10.0, 200001))
    assert np.max(np.abs(v)) == pytest.approx(0.23, abs=1e-6)


# ---------------------------------------------------------------- sampling and validation

def test_sample_returns_discrete_setpoint():
    src = source(CASE1)
    sp = src.sample(1.0)
    assert isinstance(sp, Setpoint)
    assert sp.names == ("cylinder",) and sp.pose is None and sp.valid
    x, v, _, _ = src.evaluate(1.0)
    assert sp.position[0] == float(x) and sp.velocity[0] == float(v)
    for bad in (float("nan"), float("inf"), "a", None):
        with pytest.raises(ValueError, match="time"):
            src.sample(bad)
    with pytest.raises(ValueError, match="shape"):
        src.reset([0.1, 0.2])
    with pytest.raises(ValueError, match="finite"):
        src.reset([float("nan")])
    src.reset([0.2])


def _changed(base: dict, change: dict) -> dict:
    """``base`` with ``change`` applied; a value of None removes the key."""
    m = dict(base)
    for k, v in change.items():
        if v is None:
            m.pop(k)
        else:
            m[k] = v
    return m


@pytest.mark.parametrize("change, key", [
    ({"peak_velocity": None}, "peak_velocity"),
    ({"positions": [0.1, 0.6]}, "positions[1]"),
    ({"positions": [0.1]}, "positions"),
    ({"peak_velocity": -0.1}, "peak_velocity"),
    ({"dwell": -1.0}, "dwell"),
    ({"stroke": 0.0}, "stroke"),
    ({"amplitude": 0.1}, "amplitude"),
    ({"kind": "ramp"}, "kind"),
    ({"peak_velocity": float("nan")}, "peak_velocity"),
    ({"bogus": 1.0}, "bogus"),
])
def test_point_to_point_validation_names_the_key(change, key):
    with pytest.raises(ConfigError) as err:
        source(_changed(CASE1, change))
    assert key in str(err.value)


@pytest.mark.parametrize("change, key", [
    ({"peak_velocity": 0.2}, "peak_velocity"),   # both period and peak_velocity
    ({"period": None}, "period"),                # neither
    ({"offset": 0.45}, "offset"),                # leaves the stroke
    ({"ramp_time": 0.0}, "ramp_time"),
    ({"positions": [0.1, 0.2]}, "positions"),
])
def test_sine_validation_names_the_key(change, key):
    with pytest.raises(ConfigError) as err:
        source(_changed(CASE2, change))
    assert key in str(err.value)


def test_direct_construction_rejects_nan():
    with pytest.raises(ValueError, match="t_start"):
        ProfileParams(kind="point_to_point", stroke=0.5, positions=(0.1, 0.2), peak_velocity=0.2, dwell=0.0,
                      t_start=float("nan"))
    with pytest.raises(ValueError, match="offset"):
        ProfileParams(kind="sine", stroke=0.5, offset=float("nan"), amplitude=0.1, period=1.0, ramp_time=1.0)
    with pytest.raises(ValueError, match="time must be finite"):
        source(CASE1).evaluate([0.0, float("inf")])


def test_from_mapping_roundtrip_matches_direct():
    a = from_mapping(ProfileParams, CASE1)
    b = ProfileParams(kind="point_to_point", stroke=0.5, t_start=0.5, positions=(0.05, 0.45, 0.05),
                      peak_velocity=0.23, dwell=1.0)
    assert a == b
