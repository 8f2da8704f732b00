"""Oracle tests of the ARC derivation (ehm.control.arc.arc_terms) against the plant equations.

The "true" model below is written independently from the seed's eqs 4.1–4.4 (continuity with Q2
leaving the rod chamber). Finite differences of the closed-form signals along the true dynamics must
reproduce the error identities stated in the module docstring — with *arbitrary* parameter errors θ̃.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ehm.control.arc import ArcCylinderModel, ArcParams, arc_terms

A1, A2 = 1.963e-3, 1.001e-3
V01, V02 = 2.0e-4, 2.0e-4 + A2 * 0.5
KQ1 = KQ2 = 1.5e-7
PS, PR = 16e6, 0.3e6
K1, K2, K3, VS = 60.0, 40.0, 90.0, 0.01
W3 = 1e-7  # Lyapunov weight of z3 (small so the cross term matters)
THETA_MIN = (1 / 400.0, 0.0, 0.0, -50.0, 2e8, 0.0)
THETA_MAX = (1 / 50.0, 40.0, 20.0, 50.0, 2e9, 2e-2)

# reference x_r(t) = c + a·sin(w t) and its derivatives up to jerk
RA, RW, RC = 0.1, 2.0, 0.25


def ref(t):
    s, c = math.sin(RW * t), math.cos(RW * t)
    return (RC + RA * s, RA * RW * c, -RA * RW ** 2 * s, -RA * RW ** 3 * c)


def make(theta0):
    m = ArcCylinderModel(head_area=A1, rod_area=A2, head_volume_at_zero=V01, rod_volume_at_zero=V02,
                         flow_gain_head=KQ1, flow_gain_rod=KQ2, supply_pressure=PS, tank_pressure=PR,
                         theta_initial=tuple(theta0), theta_min=THETA_MIN, theta_max=THETA_MAX,
                         adaptation_rate=(0.0,) * 6)
    p = ArcParams(k1=K1, k2=K2, k3=K3, coulomb_velocity=VS, min_pressure_drop=1.0, command_limit=1.0,
                  use_measured_supply=False, force_error_weight=W3, cylinders={"c": m})
    return p, m


def true_derivs(theta, s, u):
    """ẋ, ẍ, Ṗ1, Ṗ2 of the true model for state s = (x, v, P1, P2) and spool u."""
    x, v, P1, P2 = s
    th1, th2, th3, th4, th5, th6 = theta
    acc = th1 * (A1 * P1 - A2 * P2) - th2 * v - th3 * math.tanh(v / VS) + th4
    V1, V2 = V01 + A1 * x, V02 - A2 * x
    if u >= 0:
        Q1, Q2 = KQ1 * math.sqrt(PS - P1) * u, KQ2 * math.sqrt(P2 - PR) * u
    else:
        Q1, Q2 = KQ1 * math.sqrt(P1 - PR) * u, KQ2 * math.sqrt(PS - P2) * u
    Ci = th6 / th5
    dP1 = th5 / V1 * (-A1 * v - Ci * (P1 - P2) + Q1)
    dP2 = th5 / V2 * (A2 * v + Ci * (P1 - P2) - Q2)
    return v, acc, dP1, dP2


unit = st.floats(0.05, 0.95)


def point(draw_vals):
    (a, b, c, d, e, f, g, h, t, fx, fv, fp1, fp2) = draw_vals
    lo, hi = np.array(THETA_MIN), np.array(THETA_MAX)
    theta = lo + (hi - lo) * np.array([a, b, c, d, e, f])
    theta_hat = lo + (hi - lo) * np.array([g, h, a * 0.5 + 0.2, 1 - d, 1 - e * 0.9, f * 0.3])
    s = (0.05 + 0.4 * fx, -0.3 + 0.6 * fv, PR + (PS - PR) * fp1, PR + (PS - PR) * fp2)
    return theta, theta_hat, s, 3.0 * t


@settings(deadline=None, max_examples=60)
@given(st.tuples(*([unit] * 13)))
def test_step1_identity_z2dot(vals):
    """ż2 = θ1·z3 + θ1·F_hds − φ2ᵀθ̃ (seed 4.8–4.10) for arbitrary θ̃."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    xr, vr, ar, _ = ref(t)
    T = arc_terms(p, m, theta_hat, [0.0] * 6, *s, xr, vr, ar, PS, PR)
    _, acc, _, _ = true_derivs(theta, s, 0.0)
    z2dot = acc - ar + K1 * (s[1] - vr)
    F_hds = -K2 * T.z2 / THETA_MIN[0]
    rhs = theta[0] * T.z3 + theta[0] * F_hds - np.dot(T.phi2, theta_hat - theta)
    assert z2dot == pytest.approx(rhs, rel=1e-9, abs=1e-9 * (abs(z2dot) + 1.0))


def _fd_along(p, m, theta_hat, theta, s, t, u, h=1e-6):
    """d/dt of (F_hd, F_h) along the true flow with θ̂ frozen: central differences at h and h/2 combined
    by Richardson extrapolation (error O(h⁴)). A plain central difference at h = 1e-7 erred by 2e-4
    relative where the tanh friction term is steep (ẋ = −0.014 m/s, found by hypothesis)."""
    d = true_derivs(theta, s, u)

    def central(hh):
        vals = []
        for sign in (+1, -1):
            tt = t + sign * hh
            ss = tuple(si + sign * hh * di for si, di in zip(s, d))
            xr, vr, ar, _ = ref(tt)
            T = arc_terms(p, m, theta_hat, [0.0] * 6, *ss, xr, vr, ar, PS, PR)
            vals.append((T.F_hd, T.F_h))
        return np.array([(vals[0][0] - vals[1][0]) / (2 * hh), (vals[0][1] - vals[1][1]) / (2 * hh)])

    d1, d2 = central(h), central(0.5 * h)
    return tuple((4.0 * d2 - d1) / 3.0)


@settings(deadline=None, max_examples=40)
@given(st.tuples(*([unit] * 13)))
def test_calculable_part_plus_incalculable_equals_total_derivative(vals):
    """Ḟ_hd (finite difference) = Ḟ_hdc(with true jerk) + ∂F_hd/∂ẋ·(ẍ − ẍ̂)."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    xr, vr, ar, jr = ref(t)
    T = arc_terms(p, m, theta_hat, [0.0] * 6, *s, xr, vr, ar, PS, PR, jerk=jr)
    _, acc, _, _ = true_derivs(theta, s, 0.3)
    th = theta_hat
    acc_hat = th[0] * T.F_h - th[1] * s[1] - th[2] * math.tanh(s[1] / VS) + th[3]
    dFhd, _ = _fd_along(p, m, theta_hat, theta, s, t, 0.3)
    expected = T.F_hd_dot_c + T.dF_dx2 * (acc - acc_hat)
    assert dFhd == pytest.approx(expected, rel=2e-5, abs=1e-3 * (1 + abs(expected)) * 1e-2)


@settings(deadline=None, max_examples=40)
@given(st.tuples(*([unit] * 13)))
def test_step2_identity_z3dot(vals):
    """With u from the law: ż3 = −θ1·z2/w3 + θ̂5·f_u·u_s − φ3ᵀθ̃ (jerk known), so that the cross terms
    z2·θ1·z3 and w3·z3·(−θ1·z2/w3) of V̇ cancel."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    xr, vr, ar, jr = ref(t)
    T = arc_terms(p, m, theta_hat, [0.0] * 6, *s, xr, vr, ar, PS, PR, jerk=jr)
    u = T.u_raw
    dFhd, dFh = _fd_along(p, m, theta_hat, theta, s, t, u)
    z3dot = dFh - dFhd
    u_s = -K3 * T.z3 / (THETA_MIN[4] * T.f_u)
    phi3 = list(T.phi3)
    phi3[4] = T.f_u * u - T.f_v
    rhs = -theta[0] * T.z2 / W3 + theta_hat[4] * T.f_u * u_s - np.dot(phi3, theta_hat - theta)
    scale = abs(dFh) + abs(dFhd) + 1.0
    assert z3dot == pytest.approx(rhs, abs=2e-5 * scale)


@settings(deadline=None, max_examples=30)
@given(st.tuples(*([unit] * 13)), st.lists(st.floats(-1, 1), min_size=6, max_size=6))
def test_parameter_rate_term_matches_finite_difference(vals, direction):
    """∂F_hd/∂θ̂·θ̂̇ inside Ḟ_hdc equals the finite difference of F_hd in θ̂ (first four entries)."""
    theta, theta_hat, s, t = point(vals)
    p, m = make(theta_hat)
    xr, vr, ar, _ = ref(t)
    scale = (np.array(THETA_MAX) - np.array(THETA_MIN)) * 1e-3
    rate = np.array(direction) * scale
    T0 = arc_terms(p, m, theta_hat, [0.0] * 6, *s, xr, vr, ar, PS, PR)
    T1 = arc_terms(p, m, theta_hat, rate, *s, xr, vr, ar, PS, PR)
    h = 1e-4
    Fp = arc_terms(p, m, theta_hat + h * rate, [0.0] * 6, *s, xr, vr, ar, PS, PR).F_hd
    Fm = arc_terms(p, m, theta_hat - h * rate, [0.0] * 6, *s, xr, vr, ar, PS, PR).F_hd
    fd = (Fp - Fm) / (2 * h)
    assert T1.F_hd_dot_c - T0.F_hd_dot_c == pytest.approx(fd, rel=1e-5, abs=1e-6 * (1 + abs(fd)))


def test_valve_branch_follows_sign_of_command():
    """u > 0 uses √(Ps−P1), √(P2−Pr); u < 0 uses √(P1−Pr), √(Ps−P2); |u|·f_u·θ̂5 reproduces numerator."""
    theta_hat = np.array([1 / 100, 5.0, 2.0, 0.0, 8e8, 1e-3])
    p, m = make(theta_hat)
    s = (0.25, 0.0, 6e6, 3e6)
    for xr, sign in ((0.26, 1.0), (0.24, -1.0)):
        T = arc_terms(p, m, theta_hat, [0.0] * 6, *s, xr, 0.0, 0.0, PS, PR)
        assert math.copysign(1.0, T.u_raw) == sign
        V1, V2 = V01 + A1 * s[0], V02 - A2 * s[0]
        if sign > 0:
            fu = A1 / V1 * KQ1 * math.sqrt(PS - s[2]) + A2 / V2 * KQ2 * math.sqrt(s[3] - PR)
        else:
            fu = A1 / V1 * KQ1 * math.sqrt(s[2] - PR) + A2 / V2 * KQ2 * math.sqrt(PS - s[3])
        assert T.f_u == pytest.approx(fu, rel=1e-12)
