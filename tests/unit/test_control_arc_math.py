"""Oracle tests of the ARC derivation (ehm.control.arc.arc_terms) against the plant equations.

The "true" model below is written independently from the seed's eqs 4.1–4.4 (continuity with Q2 leaving
the rod chamber) with a valve flow gain k_v = θ7/θ5 relative to the data sheet. Finite differences of the
closed-loop signals along the true dynamics must reproduce the error identities stated in the module
docstring — with *arbitrary* parameter errors θ̃ — and the nonlinear robust terms must satisfy Yao's two
conditions for every θ in Ω_θ and every model error within its bound.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ehm.control.arc import N_THETA, AdaptiveRobustController, ArcCylinderModel, ArcParams, arc_terms
from ehm.signals import CylinderMeasurement, Reference

A1, A2 = 1.963e-3, 1.001e-3
V01, V02 = 2.0e-4, 2.0e-4 + A2 * 0.5
KQ1 = KQ2 = 1.5e-7
PS, PR = 16e6, 0.3e6
K1, K2, K3, VS = 60.0, 40.0, 90.0, 0.01
KAPPA = 30.0        # force-loop rate of the z3 normalisation (small so the cross term matters)
EPS2, EPS3, D2, D3 = 500.0, 800.0, 1.5, 300.0
THETA_MIN = (1 / 400.0, 0.0, 0.0, -50.0, 2e8, 0.0, 1e8)
THETA_MAX = (1 / 50.0, 40.0, 20.0, 50.0, 2e9, 2e-2, 3e9)
ZERO = [0.0] * N_THETA

# reference x_r(t) = c + a·sin(w t) and its derivatives up to jerk
RA, RW, RC = 0.1, 2.0, 0.25


def ref(t):
    s, c = math.sin(RW * t), math.cos(RW * t)
    return (RC + RA * s, RA * RW * c, -RA * RW ** 2 * s, -RA * RW ** 3 * c)


def make(theta0, rates=(0.0,) * N_THETA):
    m = ArcCylinderModel(head_area=A1, rod_area=A2, head_volume_at_zero=V01, rod_volume_at_zero=V02,
                         flow_gain_head=KQ1, flow_gain_rod=KQ2, supply_pressure=PS, tank_pressure=PR,
                         theta_initial=tuple(theta0), theta_min=THETA_MIN, theta_max=THETA_MAX,
                         adaptation_rate=tuple(rates))
    p = ArcParams(k1=K1, k2=K2, k3=K3, coulomb_velocity=VS, min_pressure_drop=1.0, command_limit=1.0,
                  use_measured_supply=False, force_loop_rate=KAPPA, robust_bound_step1=EPS2,
                  robust_bound_step2=EPS3, model_error_bound=D2, force_rate_error_bound=D3,
                  cylinders={"c": m})
    return p, m


def true_derivs(theta, s, u, delta=0.0):
    """ẋ, ẍ, Ṗ1, Ṗ2 of the true model for state s = (x, v, P1, P2), spool u and acceleration error Δ."""
    x, v, P1, P2 = s
    th1, th2, th3, th4, th5, th6, th7 = theta
    acc = th1 * (A1 * P1 - A2 * P2) - th2 * v - th3 * math.tanh(v / VS) + th4 + delta
    V1, V2 = V01 + A1 * x, V02 - A2 * x
    kv = th7 / th5
    if u >= 0:
        Q1, Q2 = KQ1 * math.sqrt(PS - P1) * u, KQ2 * math.sqrt(P2 - PR) * u
    else:
        Q1, Q2 = KQ1 * math.sqrt(P1 - PR) * u, KQ2 * math.sqrt(PS - P2) * u
    Ci = th6 / th5
    dP1 = th5 / V1 * (-A1 * v - Ci * (P1 - P2) + kv * Q1)
    dP2 = th5 / V2 * (A2 * v + Ci * (P1 - P2) - kv * Q2)
    return v, acc, dP1, dP2


unit = st.floats(0.05, 0.95)
N_VALS = 2 * N_THETA + 5


def point(vals):
    """θ, θ̂ anywhere in Ω_θ, a state inside the stroke and pressure range, a time."""
    lo, hi = np.array(THETA_MIN), np.array(THETA_MAX)
    theta = lo + (hi - lo) * np.array(vals[:N_THETA])
    theta_hat = lo + (hi - lo) * np.array(vals[N_THETA:2 * N_THETA])
    fx, fv, fp1, fp2, t = vals[2 * N_THETA:]
    s = (0.05 + 0.4 * fx, -0.3 + 0.6 * fv, PR + (PS - PR) * fp1, PR + (PS - PR) * fp2)
    return theta, theta_hat, s, 3.0 * t


def terms(p, m, theta_hat, s, t, jerk=False, theta_dot=ZERO):
    xr, vr, ar, jr = ref(t)
    return arc_terms(p, m, theta_hat, theta_dot, *s, xr, vr, ar, PS, PR, jerk=jr if jerk else 0.0)


@settings(deadline=None, max_examples=60)
@given(st.tuples(*([unit] * N_VALS)))
def test_step1_identity_z2dot(vals):
    """ż2 = θ1·z3 + θ1·(F_hds1 + F_hds2) − φ2ᵀθ̃ (seed 4.8–4.10) for arbitrary θ̃."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    xr, vr, ar, _ = ref(t)
    T = terms(p, m, theta_hat, s, t)
    _, acc, _, _ = true_derivs(theta, s, 0.0)
    z2dot = acc - ar + K1 * (s[1] - vr)
    assert T.F_hds1 == pytest.approx(-K2 * T.z2 / THETA_MIN[0], rel=1e-12)
    rhs = theta[0] * T.z3 + theta[0] * (T.F_hds1 + T.F_hds2) - np.dot(T.phi2, theta_hat - theta)
    assert z2dot == pytest.approx(rhs, rel=1e-9, abs=1e-9 * (abs(z2dot) + 1.0))


def _fd_along(p, m, theta_hat, theta, s, t, u, h=1e-6):
    """d/dt of (F_hd, F_h) along the true flow with θ̂ frozen: central differences at h and h/2 combined
    by Richardson extrapolation (error O(h⁴))."""
    d = true_derivs(theta, s, u)

    def central(hh):
        vals = []
        for sign in (+1, -1):
            ss = tuple(si + sign * hh * di for si, di in zip(s, d))
            T = terms(p, m, theta_hat, ss, t + sign * hh)
            vals.append((T.F_hd, T.F_h))
        return np.array([(vals[0][0] - vals[1][0]) / (2 * hh), (vals[0][1] - vals[1][1]) / (2 * hh)])

    d1, d2 = central(h), central(0.5 * h)
    return tuple((4.0 * d2 - d1) / 3.0)


@settings(deadline=None, max_examples=40)
@given(st.tuples(*([unit] * N_VALS)))
def test_calculable_part_plus_incalculable_equals_total_derivative(vals):
    """Ḟ_hd (finite difference) = Ḟ_hdc(with true jerk) + ∂F_hd/∂ẋ·(ẍ − ẍ̂)."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    T = terms(p, m, theta_hat, s, t, jerk=True)
    _, acc, _, _ = true_derivs(theta, s, 0.3)
    th = theta_hat
    acc_hat = th[0] * T.F_h - th[1] * s[1] - th[2] * math.tanh(s[1] / VS) + th[3]
    dFhd, _ = _fd_along(p, m, theta_hat, theta, s, t, 0.3)
    expected = T.F_hd_dot_c + T.dF_dx2 * (acc - acc_hat)
    assert dFhd == pytest.approx(expected, rel=1e-4, abs=1e-5 * (1 + abs(T.F_hd) + abs(expected)))


@settings(deadline=None, max_examples=40)
@given(st.tuples(*([unit] * N_VALS)))
def test_step2_identity_z3dot(vals):
    """With u from the law: ż3 = −θ1·z2/w3 + θ7·f_u·(u_cs1 + u_cs2) − φ3ᵀθ̃ (jerk known), so that the
    cross terms z2·θ1·z3 and w3·z3·(−θ1·z2/w3) of V̇ cancel."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    T = terms(p, m, theta_hat, s, t, jerk=True)
    u = T.u_raw
    dFhd, dFh = _fd_along(p, m, theta_hat, theta, s, t, u)
    z3dot = dFh - dFhd
    assert T.w3 == pytest.approx((THETA_MAX[0] * 0 + theta_hat[0] / KAPPA) ** 2, rel=1e-12)
    assert T.u_cs2 == pytest.approx(-K3 * T.z3 / (THETA_MIN[6] * T.f_u), rel=1e-12)
    rhs = (-theta[0] * T.z2 / T.w3 + theta[6] * T.f_u * (T.u_cs1 + T.u_cs2)
           - np.dot(T.phi3, theta_hat - theta))
    scale = abs(dFh) + abs(dFhd) + 1e-5 * abs(T.F_hd) + 1.0
    assert z3dot == pytest.approx(rhs, abs=1e-4 * scale)


@settings(deadline=None, max_examples=80)
@given(st.tuples(*([unit] * N_VALS)), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_nonlinear_robust_terms_satisfy_yaos_conditions(vals, fd2, fd3):
    """F_hds2: z2·θ1·F_hds2 ≤ 0 and z2·(θ1·F_hds2 − φ2ᵀθ̃ + Δ) ≤ ε2; u_cs1: w3·z3·θ7·f_u·u_cs1 ≤ 0 and
    w3·z3·(θ7·f_u·u_cs1 − φ3ᵀθ̃ − F_hx2·Δ + d3) ≤ ε3, for every θ in Ω_θ, |Δ| ≤ δ2, |d3| ≤ δ3."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    T = terms(p, m, theta_hat, s, t)
    dth = theta_hat - theta
    delta, d3 = fd2 * D2, fd3 * D3
    assert T.z2 * theta[0] * T.F_hds2 <= 0.0
    assert T.z2 * (theta[0] * T.F_hds2 - np.dot(T.phi2, dth) + delta) <= EPS2 * (1 + 1e-9)
    wz3 = T.w3 * T.z3
    assert wz3 * theta[6] * T.f_u * T.u_cs1 <= 0.0
    assert wz3 * (theta[6] * T.f_u * T.u_cs1 - np.dot(T.phi3, dth) - T.dF_dx2 * delta + d3) <= EPS3 * (1 + 1e-9)


@settings(deadline=None, max_examples=30)
@given(st.tuples(*([unit] * N_VALS)), st.lists(st.floats(-1, 1), min_size=N_THETA, max_size=N_THETA))
def test_parameter_rate_term_matches_finite_difference(vals, direction):
    """∂F_hd/∂θ̂·θ̂̇ inside Ḟ_hdc equals the finite difference of F_hd in θ̂."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    scale = (np.array(THETA_MAX) - np.array(THETA_MIN)) * 1e-3
    rate = np.array(direction) * scale
    T0 = terms(p, m, theta_hat, s, t)
    T1 = terms(p, m, theta_hat, s, t, theta_dot=list(rate))
    h = 1e-4
    Fp = terms(p, m, theta_hat + h * rate, s, t).F_hd
    Fm = terms(p, m, theta_hat - h * rate, s, t).F_hd
    fd = (Fp - Fm) / (2 * h)
    assert T1.F_hd_dot_c - T0.F_hd_dot_c == pytest.approx(fd, rel=1e-4, abs=1e-6 * (1 + abs(T0.F_hd)))


def test_valve_branch_follows_sign_of_command():
    """u > 0 uses √(Ps−P1), √(P2−Pr); u < 0 uses √(P1−Pr), √(Ps−P2); u_ca·θ̂7·f_u reproduces the adaptive
    numerator."""
    theta_hat = np.array([1 / 100, 5.0, 2.0, 0.0, 8e8, 1e-3, 6e8])
    p, m = make(theta_hat)
    s = (0.25, 0.0, 6e6, 3e6)
    for xr, sign in ((0.26, 1.0), (0.24, -1.0)):
        T = arc_terms(p, m, theta_hat, ZERO, *s, xr, 0.0, 0.0, PS, PR)
        assert math.copysign(1.0, T.u_raw) == sign
        V1, V2 = V01 + A1 * s[0], V02 - A2 * s[0]
        if sign > 0:
            fu = A1 / V1 * KQ1 * math.sqrt(PS - s[2]) + A2 / V2 * KQ2 * math.sqrt(s[3] - PR)
        else:
            fu = A1 / V1 * KQ1 * math.sqrt(s[2] - PR) + A2 / V2 * KQ2 * math.sqrt(PS - s[3])
        assert T.f_u == pytest.approx(fu, rel=1e-12)
        num = theta_hat[4] * T.f_v + theta_hat[5] * T.f_c + T.F_hd_dot_c - theta_hat[0] * T.z2 / T.w3
        assert T.u_ca * theta_hat[6] * T.f_u == pytest.approx(num, rel=1e-12)


@settings(deadline=None, max_examples=25)
@given(st.lists(st.tuples(st.floats(0.02, 0.48), st.floats(-0.5, 0.5), st.floats(0.0, 1.6e7),
                          st.floats(0.0, 1.6e7), st.floats(0.0, 0.5)), min_size=5, max_size=40))
def test_projection_keeps_every_estimate_inside_its_bounds(rows):
    """Whatever the excitation (here large rates on every parameter), θ̂ never leaves Ω_θ and its rate is
    0 where a bound stops it; Γ is the normalised rate times the range squared."""
    theta0 = (np.array(THETA_MIN) + np.array(THETA_MAX)) / 2
    rates = (50.0,) * N_THETA
    p, m = make(theta0, rates)
    assert m.gamma == pytest.approx([50.0 * (hi - lo) ** 2 for lo, hi in zip(THETA_MIN, THETA_MAX)])
    c = AdaptiveRobustController(p, ["c"])
    for x, v, p1, p2, xr in rows:
        out = c.update(Reference([xr], [0.0], [0.0]),
                       CylinderMeasurement([x], [v], [p1], [p2], supply_pressure=PS, tank_pressure=PR), 1e-3)
        assert out.ok
        th = c.theta[0]
        assert np.all(th >= np.array(THETA_MIN)) and np.all(th <= np.array(THETA_MAX))
