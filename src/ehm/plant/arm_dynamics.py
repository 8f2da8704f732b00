"""Rigid-body dynamics of the working arm (boom, arm, tool + payload), a planar 3-link serial chain.

    M(q) q̈ + C(q, q̇) q̇ + G(q) = Σ_i J_i(q)ᵀ F_i - b q̇,

q = (q1 boom vs frame, q2 arm vs boom, q3 tool vs arm) [rad] (see :mod:`ehm.kinematics.arm` for the
frames and signs), F_i [N] the force of cylinder i (positive = pushing its pins apart, e.g.
P_head A_head - P_rod A_rod), J_i = dx_i/dq_i its moment arm (the cylinder-to-joint Jacobian is
diagonal because each cylinder spans exactly one joint), b an optional viscous joint damping.

Derivation (written once, closed form). With absolute link angles θ = T q (θ1 = q1, θ2 = q1 + q2,
θ3 = q1 + q2 + q3), the centre of mass of body i is c_i = O + Σ_{j<i} l_j u(θ_j) + r_i u(θ_i + δ_i),
u(φ) = (cos φ, sin φ), where (r_i, δ_i) is the polar centre-of-mass position in the link frame. Each
body is thus a sum of "levers" (s_ij, φ_ij): s = l_j at φ = θ_j for j < i and s = r_i at
φ = θ_i + δ_i for j = i. d'Alembert per lever pair gives, in θ coordinates,

    D_jk = Σ_i m_i s_ij s_ik cos(φ_ij - φ_ik) + δ_jk I_j        (I_j about the centre of mass)
    h_j  = Σ_k S_jk θ̇_k²,  S_jk = Σ_i m_i s_ij s_ik sin(φ_ij - φ_ik)   (centrifugal/Coriolis)
    Gθ_j = g Σ_i m_i s_ij cos φ_ij

and in joint coordinates M = Tᵀ D T, C(q, q̇) q̇ = Tᵀ h, G = Tᵀ Gθ. Masses and inertias come from the
steel sections of the machine YAML (:class:`ehm.kinematics.geometry.LinkSection`); the payload is a
point mass on the tool. The hot path is plain Python floats (the plant calls it at 10-20 kHz).
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np

from ehm.kinematics.arm import ArmKinematics, ToolPose
from ehm.kinematics.geometry import ARM_CYLINDER_NAMES, ArmDescription, load_arm

__all__ = ["BodyInertia", "WorkingArmDynamics", "load_arm"]


class BodyInertia(typing.NamedTuple):
    """Rigid body of the chain: mass [kg], centre of mass (x, z) in its link frame [m], inertia about
    the centre of mass (axis along y) [kg m²]."""

    mass: float
    com: tuple[float, float]
    inertia: float


def _floats3(name: str, v) -> tuple[float, float, float]:
    try:
        n = len(v)
    except TypeError:
        raise ValueError(f"{name} must be a length-3 sequence, got {v!r}") from None
    if n != 3:
        raise ValueError(f"{name} must have 3 entries, got {n}")
    a, b, c = float(v[0]), float(v[1]), float(v[2])
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise ValueError(f"{name} must be finite, got {(a, b, c)}")
    return a, b, c


class WorkingArmDynamics:
    """Planar multibody model of the working arm driven by the boom, arm and tilt cylinders.

    Parameters
    ----------
    params : ArmDescription
        Geometry, steel sections + payload (``inertia``) and machine body (for the tipping moment),
        e.g. ``load_arm("config/machine/wheel_loader_arm.yaml")``.

    Attributes
    ----------
    names : ("boom", "arm", "tilt")
    cylinders : ArmCylinders (CylinderGeometry boom, arm, tilt)
    kinematics : ArmKinematics
    bodies : tuple of BodyInertia (boom, arm, tool including the payload)
    """

    names = ARM_CYLINDER_NAMES

    def __init__(self, params: ArmDescription):
        if not isinstance(params, ArmDescription):
            raise TypeError(f"params must be an ArmDescription, got {type(params).__name__}")
        self.params = params
        geo, ine = params.geometry, params.inertia
        self.kinematics = ArmKinematics(geo)
        self.cylinders = geo.cylinders
        self.gravity_acceleration = ine.gravity
        rho = ine.steel_density
        L = geo.link_lengths
        self.link_bodies = []  # steel links alone (no payload)
        for i, sec in enumerate((ine.boom, ine.arm, ine.tool)):
            self.link_bodies.append(BodyInertia(sec.mass(L[i], rho), (0.5 * L[i], 0.0), sec.inertia(L[i], rho)))
        bodies = list(self.link_bodies)
        # tool + payload point mass -> one composite body (parallel-axis theorem)
        mt, (ctx, ctz), it = bodies[2]
        mp = ine.payload_mass
        px, pz = ine.payload_point
        m = mt + mp
        cx, cz = (mt * ctx + mp * px) / m, (mt * ctz + mp * pz) / m
        icom = it + mt * ((ctx - cx) ** 2 + (ctz - cz) ** 2) + mp * ((px - cx) ** 2 + (pz - cz) ** 2)
        bodies[2] = BodyInertia(m, (cx, cz), icom)
        self.bodies = tuple(bodies)
        self._m = tuple(b.mass for b in bodies)
        self._r = tuple(math.hypot(*b.com) for b in bodies)
        self._d = tuple(math.atan2(b.com[1], b.com[0]) for b in bodies)
        self._I = tuple(b.inertia for b in bodies)
        self._l = tuple(float(v) for v in L)
        self._o = (float(geo.boom_pivot[0]), float(geo.boom_pivot[1]))
        m1, m2, m3 = self._m
        r1, r2, r3 = self._r
        l1, l2, _ = self._l
        I1, I2, I3 = self._I
        # configuration-independent parts of D
        self._D11 = m1 * r1 * r1 + I1 + (m2 + m3) * l1 * l1
        self._D22 = m2 * r2 * r2 + I2 + m3 * l2 * l2
        self._D33 = m3 * r3 * r3 + I3
        self._k12a, self._k12b = m2 * l1 * r2, m3 * l1 * l2
        self._k13 = m3 * l1 * r3
        self._k23 = m3 * l2 * r3
        g = ine.gravity
        self._g1a, self._g1b = g * m1 * r1, g * (m2 + m3) * l1
        self._g2a, self._g2b = g * m2 * r2, g * m3 * l2
        self._g3 = g * m3 * r3
        self._tri = self.kinematics._tri
        self._l0 = self.kinematics._l0

    # ------------------------------------------------------------ properties
    @property
    def payload_mass(self) -> float:
        """Payload point mass on the tool [kg] (set it through the params, see :meth:`with_payload`)."""
        return self.params.inertia.payload_mass

    @property
    def arm_mass(self) -> float:
        """Total mass of boom, arm, tool and payload [kg]."""
        return sum(self._m)

    def with_payload(self, mass: float) -> "WorkingArmDynamics":
        """A new model identical but for the payload mass [kg] (>= 0)."""
        ine = dataclasses.replace(self.params.inertia, payload_mass=float(mass))
        return WorkingArmDynamics(dataclasses.replace(self.params, inertia=ine))

    # ------------------------------------------------------- kinematic maps
    def cylinder_positions(self, q) -> np.ndarray:
        """Cylinder rod extensions x (3,) [m] at joint angles q (3,) [rad]."""
        return self.kinematics.cylinder_positions(q)

    def joint_angles(self, x) -> np.ndarray:
        """Joint angles q (3,) [rad] at cylinder rod extensions x (3,) [m]."""
        return self.kinematics.joint_angles(x)

    def cylinder_velocities(self, q, qd) -> np.ndarray:
        """Cylinder velocities ẋ_i = (dx_i/dq_i) q̇_i (3,) [m/s] at q [rad], q̇ [rad/s]."""
        return self.kinematics.joint_jacobian(q) * np.asarray(_floats3("qd", qd))

    def joint_velocities(self, x, xd) -> np.ndarray:
        """Joint velocities q̇ (3,) [rad/s] from cylinder positions x [m] and velocities ẋ [m/s]."""
        q = self.joint_angles(x)
        return np.asarray(_floats3("xd", xd)) / self.kinematics.joint_jacobian(q)

    def cylinder_accelerations(self, q, qd, qdd) -> np.ndarray:
        """Cylinder accelerations ẍ_i = J_i q̈_i + (dJ_i/dq_i) q̇_i² (3,) [m/s²]."""
        q3, v3, a3 = _floats3("q", q), _floats3("qd", qd), _floats3("qdd", qdd)
        k = self.kinematics
        return np.array([k.transmission(i, q3[i]) * a3[i] + k.transmission_derivative(i, q3[i]) * v3[i] ** 2
                         for i in range(3)])

    def tool_pose(self, q) -> ToolPose:
        """Tool tip pose (x, z, pitch) [m, m, rad] in base_link at joint angles q."""
        return self.kinematics.forward_joints(q)

    def joint_jacobian(self, q) -> np.ndarray:
        """Cylinder moment arms dx_i/dq_i (3,) [m/rad] (the diagonal cylinder Jacobian)."""
        return self.kinematics.joint_jacobian(q)

    # ----------------------------------------------------------- dynamics
    def _D(self, q1: float, q2: float, q3: float):
        _, d2, d3 = self._d
        t1 = q1
        t2 = q1 + q2
        t3 = t2 + q3
        D12 = self._k12a * math.cos(t1 - t2 - d2) + self._k12b * math.cos(t1 - t2)
        D13 = self._k13 * math.cos(t1 - t3 - d3)
        D23 = self._k23 * math.cos(t2 - t3 - d3)
        return self._D11, self._D22, self._D33, D12, D13, D23

    def _M(self, q1: float, q2: float, q3: float):
        D11, D22, D33, D12, D13, D23 = self._D(q1, q2, q3)
        M33 = D33
        M23 = D23 + D33
        M22 = D22 + 2.0 * D23 + D33
        M13 = D13 + D23 + D33
        M12 = D12 + D13 + M22
        M11 = D11 + 2.0 * (D12 + D13) + M22
        return M11, M22, M33, M12, M13, M23

    def _h(self, q1, q2, q3, w1, w2, w3):
        """Tᵀ h: the Coriolis/centrifugal joint torques C(q, q̇) q̇ [N m]."""
        _, d2, d3 = self._d
        t2 = q1 + q2
        t3 = t2 + q3
        o1 = w1
        o2 = w1 + w2
        o3 = o2 + w3
        S12 = self._k12a * math.sin(q1 - t2 - d2) + self._k12b * math.sin(q1 - t2)
        S13 = self._k13 * math.sin(q1 - t3 - d3)
        S23 = self._k23 * math.sin(t2 - t3 - d3)
        a1, a2, a3 = o1 * o1, o2 * o2, o3 * o3
        h1 = S12 * a2 + S13 * a3
        h2 = -S12 * a1 + S23 * a3
        h3 = -S13 * a1 - S23 * a2
        return h1 + h2 + h3, h2 + h3, h3

    def _G(self, q1, q2, q3):
        d1, d2, d3 = self._d
        t2 = q1 + q2
        t3 = t2 + q3
        G1 = self._g1a * math.cos(q1 + d1) + self._g1b * math.cos(q1)
        G2 = self._g2a * math.cos(t2 + d2) + self._g2b * math.cos(t2)
        G3 = self._g3 * math.cos(t3 + d3)
        return G1 + G2 + G3, G2 + G3, G3

    def _ratio(self, i: int, q: float) -> float:
        a, b, off, _ = self._tri[i]
        phi = q + off
        return a * b * math.sin(phi) / math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(phi))

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space mass matrix M(q) (3, 3) [kg m²], symmetric positive definite."""
        M11, M22, M33, M12, M13, M23 = self._M(*_floats3("q", q))
        return np.array([[M11, M12, M13], [M12, M22, M23], [M13, M23, M33]])

    def coriolis(self, q, qd) -> np.ndarray:
        """Coriolis and centrifugal torques C(q, q̇) q̇ (3,) [N m]."""
        return np.array(self._h(*_floats3("q", q), *_floats3("qd", qd)))

    def gravity(self, q) -> np.ndarray:
        """Gravity torques G(q) = ∂V/∂q (3,) [N m] (the torques gravity needs to be held against)."""
        return np.array(self._G(*_floats3("q", q)))

    def com_positions(self, q) -> np.ndarray:
        """Centres of mass of boom, arm, tool+payload (3, 2) [m] in base_link."""
        q1, q2, q3 = _floats3("q", q)
        th = (q1, q1 + q2, q1 + q2 + q3)
        out = []
        bx, bz = self._o
        for i in range(3):
            out.append((bx + self._r[i] * math.cos(th[i] + self._d[i]), bz + self._r[i] * math.sin(th[i] + self._d[i])))
            bx += self._l[i] * math.cos(th[i])
            bz += self._l[i] * math.sin(th[i])
        return np.array(out)

    def potential_energy(self, q) -> float:
        """Gravitational potential energy V(q) = g Σ m_i z_ci [J] (zero level z = 0, the ground)."""
        z = self.com_positions(q)[:, 1]
        return float(self.gravity_acceleration * sum(m * zi for m, zi in zip(self._m, z)))

    def kinetic_energy(self, q, qd) -> float:
        """Kinetic energy ½ q̇ᵀ M(q) q̇ [J]."""
        v = np.asarray(_floats3("qd", qd))
        return float(0.5 * v @ self.mass_matrix(q) @ v)

    def joint_torques(self, q, cylinder_forces) -> np.ndarray:
        """Joint torques τ_i = (dx_i/dq_i) F_i (3,) [N m] of cylinder forces F (3,) [N]."""
        return self.kinematics.joint_jacobian(q) * np.asarray(_floats3("cylinder_forces", cylinder_forces))

    def forward_dynamics(self, q, qd, cylinder_forces, joint_damping=0.0) -> np.ndarray:
        """Joint accelerations q̈ (3,) [rad/s²].

        Parameters
        ----------
        q : (3,) joint angles [rad]; qd : (3,) joint velocities [rad/s]
        cylinder_forces : (3,) cylinder forces F_i [N] (positive extends), τ_i = (dx_i/dq_i) F_i
        joint_damping : float or (3,) viscous joint damping b [N m s/rad] (default 0)

        Raises
        ------
        ValueError
            Wrong lengths or non-finite values. (Use :meth:`forward_dynamics_fast` in a hot loop
            whose inputs are already checked.)
        """
        q3, v3, f3 = _floats3("q", q), _floats3("qd", qd), _floats3("cylinder_forces", cylinder_forces)
        if np.ndim(joint_damping) == 0:
            b = float(joint_damping)
            b3 = (b, b, b)
        else:
            b3 = _floats3("joint_damping", joint_damping)
        if not all(math.isfinite(v) and v >= 0 for v in b3):
            raise ValueError(f"joint_damping must be finite and >= 0, got {joint_damping!r}")
        return np.array(self.forward_dynamics_fast(q3, v3, f3, b3))

    def forward_dynamics_fast(self, q, qd, cylinder_forces, joint_damping=(0.0, 0.0, 0.0)):
        """As :meth:`forward_dynamics` but plain floats in and a tuple out, without input checks.

        q, qd, cylinder_forces, joint_damping: length-3 sequences of floats. Returns (q̈1, q̈2, q̈3).
        """
        q1, q2, q3 = q[0], q[1], q[2]
        w1, w2, w3 = qd[0], qd[1], qd[2]
        M11, M22, M33, M12, M13, M23 = self._M(q1, q2, q3)
        c1, c2, c3 = self._h(q1, q2, q3, w1, w2, w3)
        g1, g2, g3 = self._G(q1, q2, q3)
        r = self._ratio
        b1 = r(0, q1) * cylinder_forces[0] - c1 - g1 - joint_damping[0] * w1
        b2 = r(1, q2) * cylinder_forces[1] - c2 - g2 - joint_damping[1] * w2
        b3 = r(2, q3) * cylinder_forces[2] - c3 - g3 - joint_damping[2] * w3
        # symmetric 3x3 solve by cofactors (M is SPD and well conditioned within the strokes)
        A11 = M22 * M33 - M23 * M23
        A12 = M13 * M23 - M12 * M33
        A13 = M12 * M23 - M13 * M22
        A22 = M11 * M33 - M13 * M13
        A23 = M12 * M13 - M11 * M23
        A33 = M11 * M22 - M12 * M12
        det = M11 * A11 + M12 * A12 + M13 * A13
        return ((A11 * b1 + A12 * b2 + A13 * b3) / det,
                (A12 * b1 + A22 * b2 + A23 * b3) / det,
                (A13 * b1 + A23 * b2 + A33 * b3) / det)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """Joint torques τ = M q̈ + C q̇ + G (3,) [N m] that produce q̈ at (q, q̇)."""
        return self.mass_matrix(q) @ np.asarray(_floats3("qdd", qdd)) + self.coriolis(q, qd) + self.gravity(q)

    def static_cylinder_forces(self, q) -> np.ndarray:
        """Cylinder forces F_i = G_i / (dx_i/dq_i) (3,) [N] that hold the arm still at q."""
        return self.gravity(q) / self.kinematics.joint_jacobian(q)

    # ----------------------------------------------------------- stability
    def static_tipping_gradient(self, q) -> np.ndarray:
        """∂M_s/∂q (3,) [N m/rad] of the static tipping moment (:meth:`tipping_moment` with qd = qdd = 0,
        the counterweight held): M_s = const + g Σ_i m_i x_i(q), x_i the horizontal position of body i's
        centre of mass, so ∂M_s/∂q_k = −g Σ_i m_i Σ_{j ≤ i, j ≥ k} s_ij sin(φ_ij) (the levers of x_i)."""
        q1, q2, q3 = _floats3("q", q)
        th = (q1, q1 + q2, q1 + q2 + q3)
        g = self.gravity_acceleration
        dth = [0.0, 0.0, 0.0]     # ∂M_s/∂θ_j (θ_j = q_1 + … + q_j)
        for i in range(3):
            levers = [(self._l[j], th[j], j) for j in range(i)] + [(self._r[i], th[i] + self._d[i], i)]
            for s, phi, j in levers:
                dth[j] -= g * self._m[i] * s * math.sin(phi)
        return np.array([dth[0] + dth[1] + dth[2], dth[1] + dth[2], dth[2]])

    def tipping_acceleration_sensitivity(self, q) -> np.ndarray:
        """∂M/∂q̈ (3,) [N m/(rad/s²)] at q, q̇ = 0: the d'Alembert part of :meth:`tipping_moment` is linear in
        q̈ there, M(q, 0, q̈) − M(q) = Σ_k q̈_k ∂M/∂q̈_k, with ∂M/∂α_j = Σ_i m_i s_ij (z_i sin φ_ij + x_i cos φ_ij)
        + I_j (α_j = q̈_1 + … + q̈_j; x_i, z_i the centre of mass of body i, s_ij, φ_ij its levers)."""
        q1, q2, q3 = _floats3("q", q)
        th = (q1, q1 + q2, q1 + q2 + q3)
        dal = [self._I[0], self._I[1], self._I[2]]
        for i in range(3):
            levers = [(self._l[j], th[j], j) for j in range(i)] + [(self._r[i], th[i] + self._d[i], i)]
            x, z = self._o
            for s, phi, _ in levers:
                x += s * math.cos(phi)
                z += s * math.sin(phi)
            for s, phi, j in levers:
                dal[j] += self._m[i] * s * (z * math.sin(phi) + x * math.cos(phi))
        return np.array([dal[0] + dal[1] + dal[2], dal[1] + dal[2], dal[2]])

    def tipping_moment(self, q, qd=None, qdd=None, counterweight_position: typing.Optional[float] = None) -> float:
        """Moment about the front axle line (the y-axis through the base_link origin) [N m].

        Sum over chassis, counterweight, boom, arm and tool+payload of the moment of gravity and,
        when ``qd`` / ``qdd`` are given, of the arm bodies' d'Alembert inertial forces and couples
        (qd = qdd = 0 by default: the static tipping moment). Sign: positive = tipping forward
        (about +y, nose down). The machine does not tip over the front axle while it is negative;
        -tipping_moment is the stability margin. ``counterweight_position`` [m] (rod extension of
        the counterweight cylinder) defaults to the held position of the machine description.
        """
        q1, q2, q3 = _floats3("q", q)
        w = (0.0, 0.0, 0.0) if qd is None else _floats3("qd", qd)
        a = (0.0, 0.0, 0.0) if qdd is None else _floats3("qdd", qdd)
        mach = self.params.machine
        g = self.gravity_acceleration
        cw = mach.counterweight_com(counterweight_position)
        total = g * (mach.chassis_mass * mach.chassis_com[0] + mach.counterweight_mass * cw[0])
        th = (q1, q1 + q2, q1 + q2 + q3)
        om = (w[0], w[0] + w[1], w[0] + w[1] + w[2])
        al = (a[0], a[0] + a[1], a[0] + a[1] + a[2])
        for i in range(3):
            levers = [(self._l[j], th[j], j) for j in range(i)] + [(self._r[i], th[i] + self._d[i], i)]
            x, z = self._o
            ax = az = 0.0
            for s, phi, j in levers:
                c, sn = math.cos(phi), math.sin(phi)
                x += s * c
                z += s * sn
                ax += s * (-al[j] * sn - om[j] ** 2 * c)
                az += s * (al[j] * c - om[j] ** 2 * sn)
            m = self._m[i]
            fx, fz = -m * ax, -m * (g + az)
            total += z * fx - x * fz + self._I[i] * al[i]
        return float(total)
