"""Working-arm multibody dynamics: energy conservation, G = dV/dq, M from kinetic energy, Lagrange
Coriolis terms, static holding, virtual work, tipping moment from angular momentum."""

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm import config
from ehm.config import ConfigError
from ehm.kinematics import ArmInertia, LinkSection, load_arm
from ehm.plant.arm_dynamics import WorkingArmDynamics

CFG = config.CONFIG_DIR / "machine" / "wheel_loader_arm.yaml"
DESC = load_arm(CFG)
DYN = WorkingArmDynamics(DESC)
LIM = DYN.kinematics.joint_limits
fr = st.floats(0.0, 1.0)
vel = st.floats(-1.0, 1.0)
q_strategy = st.tuples(fr, fr, fr).map(lambda f: LIM[:, 0] + np.array(f) * (LIM[:, 1] - LIM[:, 0]))
qd_strategy = st.tuples(vel, vel, vel).map(np.array)


def com_and_angles(q):
    """Independent oracle: centres of mass by chaining the link frames with the BodyInertia data."""
    o = np.array(DESC.geometry.boom_pivot, dtype=float)
    th = np.cumsum(q)
    out = []
    for i, b in enumerate(DYN.bodies):
        c, s = math.cos(th[i]), math.sin(th[i])
        out.append(o + np.array([c * b.com[0] - s * b.com[1], s * b.com[0] + c * b.com[1]]))
        o = o + DESC.geometry.link_lengths[i] * np.array([c, s])
    return np.array(out), th


def kinetic_energy_fd(q, qd, h=1e-6):
    p1, t1 = com_and_angles(q + h * qd)
    p0, t0 = com_and_angles(q - h * qd)
    v, w = (p1 - p0) / (2 * h), (t1 - t0) / (2 * h)
    return sum(0.5 * b.mass * v[i] @ v[i] + 0.5 * b.inertia * w[i] ** 2 for i, b in enumerate(DYN.bodies))


# ---------------------------------------------------------------- mass data
def test_section_mass_and_inertia_by_numerical_integration():
    sec, L, rho = DESC.inertia.boom, DESC.geometry.boom_length, DESC.inertia.steel_density
    n = 400
    xs = (np.arange(n) + 0.5) / n * L - L / 2
    zs = (np.arange(n) + 0.5) / n * sec.height - sec.height / 2
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    # out-of-plane thickness of the box at height z: full width in the flanges, 2 walls in the webs
    t = np.where(np.abs(Z) > sec.height / 2 - sec.wall, sec.width, 2 * sec.wall)
    dm = rho * t * (L / n) * (sec.height / n)
    assert sec.mass(L, rho) == pytest.approx(dm.sum(), rel=1e-3)
    assert sec.inertia(L, rho) == pytest.approx((dm * (X ** 2 + Z ** 2)).sum(), rel=1e-3)


def test_payload_enters_the_tool_body_and_total_mass():
    total = sum(b.mass for b in DYN.link_bodies) + DESC.inertia.payload_mass
    assert DYN.arm_mass == pytest.approx(total)
    empty = DYN.with_payload(0.0)
    assert empty.payload_mass == 0.0 and empty.bodies[2] == empty.link_bodies[2]
    assert DYN.payload_mass == DESC.inertia.payload_mass


# -------------------------------------------------------------- M, C, G
@settings(deadline=None, max_examples=60)
@given(q_strategy, qd_strategy)
def test_mass_matrix_spd_and_equals_kinetic_energy(q, qd):
    M = DYN.mass_matrix(q)
    np.testing.assert_allclose(M, M.T, atol=0)
    assert np.min(np.linalg.eigvalsh(M)) > 0
    assert DYN.kinetic_energy(q, qd) == pytest.approx(kinetic_energy_fd(q, qd), rel=1e-7, abs=1e-9)


@settings(deadline=None, max_examples=60)
@given(q_strategy)
def test_gravity_is_gradient_of_potential(q):
    h = 1e-6
    fd = [(DYN.potential_energy(q + h * e) - DYN.potential_energy(q - h * e)) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(DYN.gravity(q), fd, rtol=1e-6, atol=1e-4)
    # and the potential itself from the independent centre-of-mass chain
    p, _ = com_and_angles(q)
    g = DESC.inertia.gravity
    assert DYN.potential_energy(q) == pytest.approx(g * sum(b.mass * p[i][1] for i, b in enumerate(DYN.bodies)))


@settings(deadline=None, max_examples=60)
@given(q_strategy, qd_strategy)
def test_coriolis_matches_lagrange_from_mass_matrix(q, qd):
    # C(q, q̇) q̇ = Ṁ q̇ - ½ ∂(q̇ᵀ M q̇)/∂q, all by finite differences of M
    h = 1e-6
    Mdot = (DYN.mass_matrix(q + h * qd) - DYN.mass_matrix(q - h * qd)) / (2 * h)
    grad = np.array([(qd @ DYN.mass_matrix(q + h * e) @ qd - qd @ DYN.mass_matrix(q - h * e) @ qd) / (2 * h)
                     for e in np.eye(3)])
    np.testing.assert_allclose(DYN.coriolis(q, qd), Mdot @ qd - 0.5 * grad, atol=1e-5)


# ------------------------------------------------------ energy conservation
def _rk4(q, qd, dt, n, forces=(0.0, 0.0, 0.0)):
    f = DYN.forward_dynamics_fast
    z = (0.0, 0.0, 0.0)
    q, qd = list(map(float, q)), list(map(float, qd))
    for _ in range(n):
        a1 = f(q, qd, forces, z)
        q2 = [q[i] + 0.5 * dt * qd[i] for i in range(3)]
        v2 = [qd[i] + 0.5 * dt * a1[i] for i in range(3)]
        a2 = f(q2, v2, forces, z)
        q3 = [q[i] + 0.5 * dt * v2[i] for i in range(3)]
        v3 = [qd[i] + 0.5 * dt * a2[i] for i in range(3)]
        a3 = f(q3, v3, forces, z)
        q4 = [q[i] + dt * v3[i] for i in range(3)]
        v4 = [qd[i] + dt * a3[i] for i in range(3)]
        a4 = f(q4, v4, forces, z)
        q = [q[i] + dt / 6 * (qd[i] + 2 * v2[i] + 2 * v3[i] + v4[i]) for i in range(3)]
        qd = [qd[i] + dt / 6 * (a1[i] + 2 * a2[i] + 2 * a3[i] + a4[i]) for i in range(3)]
    return np.array(q), np.array(qd)


def test_free_arm_conserves_energy_over_two_seconds():
    q0 = np.array([LIM[0, 1], LIM[1, 1], LIM[2, 0]])  # boom up, arm out: it falls and swings
    qd0 = np.array([0.2, -0.5, 1.0])
    E0 = DYN.kinetic_energy(q0, qd0) + DYN.potential_energy(q0)
    dt, steps = 2e-4, 1000
    q, qd = q0, qd0
    kmax, drift = DYN.kinetic_energy(q0, qd0), 0.0
    for _ in range(10):  # 10 x 0.2 s = 2 s
        q, qd = _rk4(q, qd, dt, steps)
        kin = DYN.kinetic_energy(q, qd)
        kmax = max(kmax, kin)
        drift = max(drift, abs(kin + DYN.potential_energy(q) - E0))
    assert kmax > 1e3  # the test is not trivial: the arm really moved (J of kinetic energy)
    assert drift / abs(E0) < 1e-6
    assert drift / kmax < 1e-6  # also relative to the energy exchanged


# ---------------------------------------------------------- static holding
@settings(deadline=None, max_examples=60)
@given(q_strategy)
def test_static_forces_hold_the_arm(q):
    F = DYN.static_cylinder_forces(q)
    np.testing.assert_allclose(DYN.forward_dynamics(q, np.zeros(3), F), 0.0, atol=1e-9)
    # virtual work: F_i dx_i = dV for a small motion of joint i alone
    h = 1e-6
    for i, e in enumerate(np.eye(3)):
        dx = (DYN.cylinder_positions(q + h * e) - DYN.cylinder_positions(q - h * e))[i]
        dV = DYN.potential_energy(q + h * e) - DYN.potential_energy(q - h * e)
        assert F[i] * dx == pytest.approx(dV, rel=1e-6, abs=1e-9)


@settings(deadline=None, max_examples=60)
@given(q_strategy, qd_strategy, st.tuples(*[st.floats(-3e4, 3e4)] * 3))
def test_cylinder_power_equals_joint_power_and_inverse_dynamics(q, qd, F):
    F = np.array(F)
    assert F @ DYN.cylinder_velocities(q, qd) == pytest.approx(DYN.joint_torques(q, F) @ qd, rel=1e-12, abs=1e-9)
    qdd = DYN.forward_dynamics(q, qd, F, joint_damping=5.0)
    np.testing.assert_allclose(DYN.inverse_dynamics(q, qd, qdd), DYN.joint_torques(q, F) - 5.0 * qd,
                               rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(DYN.joint_velocities(DYN.cylinder_positions(q), DYN.cylinder_velocities(q, qd)), qd,
                               atol=1e-10)


@settings(deadline=None, max_examples=40)
@given(q_strategy, qd_strategy, qd_strategy)
def test_cylinder_accelerations_match_finite_differences(q, qd, qdd):
    h = 1e-4
    def x(t):
        return DYN.cylinder_positions(q + qd * t + 0.5 * qdd * t * t)
    fd = (x(h) - 2 * x(0.0) + x(-h)) / h ** 2
    np.testing.assert_allclose(DYN.cylinder_accelerations(q, qd, qdd), fd, atol=1e-5)


# -------------------------------------------------------------- tipping
def _angular_momentum(q, qd, h=1e-6):
    """H_y about the base_link origin (sign: about +y) from the independent COM chain."""
    p1, t1 = com_and_angles(q + h * qd)
    p0, t0 = com_and_angles(q - h * qd)
    p, _ = com_and_angles(q)
    v, w = (p1 - p0) / (2 * h), (t1 - t0) / (2 * h)
    Hy = 0.0
    for i, b in enumerate(DYN.bodies):
        Hy += b.mass * (p[i][1] * v[i][0] - p[i][0] * v[i][1]) - b.inertia * w[i]  # r x v (y), ω_y = -θ̇
    return Hy


def test_static_tipping_moment_is_moment_of_weights():
    q = np.mean(LIM, axis=1)
    p, _ = com_and_angles(q)
    m = DESC.machine
    g = DESC.inertia.gravity
    expect = g * (m.chassis_mass * m.chassis_com[0] + m.counterweight_mass * m.counterweight_com()[0]
                  + sum(b.mass * p[i][0] for i, b in enumerate(DYN.bodies)))
    assert DYN.tipping_moment(q) == pytest.approx(expect, rel=1e-12)
    # more payload at a forward tool -> more forward tipping; a rearward counterweight -> less
    assert DYN.with_payload(200.0).tipping_moment(q) > DYN.tipping_moment(q)
    assert DYN.tipping_moment(q, counterweight_position=m.counterweight_cylinder.stroke) < DYN.tipping_moment(q)
    assert DYN.tipping_moment(q) < 0  # the described machine stands


@settings(deadline=None, max_examples=30)
@given(q_strategy, qd_strategy, qd_strategy)
def test_dynamic_tipping_moment_is_gravity_moment_minus_angular_momentum_rate(q, qd, qdd):
    h = 1e-4
    def H(t):
        return _angular_momentum(q + qd * t + 0.5 * qdd * t * t, qd + qdd * t)
    dH = (H(h) - H(-h)) / (2 * h)
    # the oracle nests two central differences (velocities inside H, then dH/dt): its round-off is
    # ~1e-3 N·m on moments of ~7 kN·m, hence the relative term (hypothesis found 1.1e-3 at 6.6 kN·m)
    assert DYN.tipping_moment(q, qd, qdd) == pytest.approx(DYN.tipping_moment(q) - dH, abs=1e-3, rel=1e-6)


# -------------------------------------------------------------- bad input
def test_bad_input_raises_value_error():
    q = np.mean(LIM, axis=1)
    with pytest.raises(ValueError):
        DYN.forward_dynamics(q, [0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        DYN.forward_dynamics(q, [0.0, float("nan"), 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        DYN.forward_dynamics(q, np.zeros(3), np.zeros(3), joint_damping=-1.0)
    with pytest.raises(ValueError):
        DYN.mass_matrix([0.0, 0.0, float("inf")])
    with pytest.raises(TypeError):
        WorkingArmDynamics(DESC.geometry)


def test_invalid_inertia_config_names_the_key():
    raw = copy.deepcopy(config.load_yaml(CFG)["inertia"])
    raw["steel_density"] = -1.0
    with pytest.raises(ConfigError, match="inertia"):
        config.from_mapping(ArmInertia, raw, "inertia")
    with pytest.raises(ConfigError, match="wall"):
        config.from_mapping(LinkSection, {"width": 0.1, "height": 0.1, "wall": 0.06}, "inertia.arm")
    raw = copy.deepcopy(config.load_yaml(CFG)["inertia"])
    del raw["payload_mass"]
    with pytest.raises(ConfigError, match="payload_mass"):
        config.from_mapping(ArmInertia, raw, "inertia")
