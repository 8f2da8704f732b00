"""Kinematics of the working arm: cylinder positions <-> joint angles <-> tool pose.

Conventions (see :mod:`ehm.kinematics.geometry` and ``config/machine/wheel_loader_arm.yaml``):
``base_link`` has x forward, z up, origin on the ground below the front axle. Joint angles
q = (q1 boom vs frame, q2 arm vs boom, q3 tool vs arm) [rad] are measured towards +z. The tool pose
is the tool tip T: (x, z) [m] in base_link and pitch [rad], a rotation of the tool about +y, so
pitch = -(q1 + q2 + q3) and positive pitch turns the tool's x-axis towards -z (tip down).
Cylinder positions x are rod extensions from fully retracted [m] (0 <= x <= stroke).

Every cylinder is pinned between two adjacent bodies, so its length depends on one joint only
(law of cosines), and the cylinder-to-joint Jacobian is diagonal.
"""

from __future__ import annotations

import math
import typing

import numpy as np

from ehm.kinematics.geometry import ARM_CYLINDER_NAMES, ArmGeometry

#: Tolerance [m] / [rad] within which a solution on a stroke/joint limit still counts as within it
#: (absorbs floating-point round-off of FK∘IK at the very end of the stroke).
LIMIT_TOLERANCE = 1e-9
#: Targets farther than this multiple of the arm's total reach from the boom pivot are first pulled
#: back radially onto that distance before the nearest-reachable search (keeps the search finite).
FAR_TARGET_FACTOR = 10.0


class ToolPose(typing.NamedTuple):
    """Tool tip pose in base_link: x forward [m], z up [m], pitch about +y [rad] (positive = tip down).

    ``forward`` returns pitch = -(q1 + q2 + q3) unwrapped (continuous over the workspace; for the
    shipped machine it spans about [-0.8, 4.8] rad); ``inverse`` accepts any 2*pi-equivalent pitch.
    """

    x: float
    z: float
    pitch: float


class IKResult(typing.NamedTuple):
    """Result of :meth:`ArmKinematics.inverse`.

    cylinder_positions (3,) [m] and joint_angles (3,) [rad] of the returned solution (always within
    stroke); pose: the tool pose they achieve (the target itself when reachable); reachable: True if
    the target is reached within the limits; reason: "ok" or why not.
    """

    cylinder_positions: np.ndarray
    joint_angles: np.ndarray
    pose: ToolPose
    reachable: bool
    reason: str


def _vec3(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _wrap(angle: float) -> float:
    """Angle wrapped into [-pi, pi] [rad]."""
    return math.remainder(angle, 2.0 * math.pi)


class ArmKinematics:
    """Forward/inverse kinematics and Jacobians of the working arm.

    Parameters
    ----------
    geometry : ArmGeometry
        Arm and cylinder geometry.
    pitch_weight : float, optional
        Length [m] by which a pitch error [rad] is weighted against position errors [m] when searching
        the nearest reachable pose. Default: the tool length (an angle error of 1 rad then counts
        like the tool-tip displacement it causes).
    """

    names = ARM_CYLINDER_NAMES

    def __init__(self, geometry: ArmGeometry, pitch_weight: typing.Optional[float] = None):
        if not isinstance(geometry, ArmGeometry):
            raise TypeError(f"geometry must be an ArmGeometry, got {type(geometry).__name__}")
        self.geometry = geometry
        self._l = tuple(float(v) for v in geometry.link_lengths)
        self._o = (float(geometry.boom_pivot[0]), float(geometry.boom_pivot[1]))
        self._tri = tuple(geometry.cylinder_triangle(i) for i in range(3))
        self._l0 = tuple(c.retracted_length for c in geometry.cylinders)
        self._stroke = tuple(c.stroke for c in geometry.cylinders)
        lim = geometry.joint_limits
        self._qlo = tuple(r[0] for r in lim)
        self._qhi = tuple(r[1] for r in lim)
        self._qmid = tuple(0.5 * (r[0] + r[1]) for r in lim)
        # elbow branch of the arm joint: the sign of q2 over its (validated) range
        self._elbow = 1.0 if math.sin(self._qmid[1]) > 0 else -1.0
        self.pitch_weight = float(self._l[2] if pitch_weight is None else pitch_weight)
        if not (math.isfinite(self.pitch_weight) and self.pitch_weight > 0):
            raise ValueError(f"pitch_weight must be finite and > 0 [m], got {pitch_weight}")

    # ------------------------------------------------------------------ limits
    @property
    def stroke(self) -> np.ndarray:
        """Cylinder strokes (3,) [m]."""
        return np.array(self._stroke)

    @property
    def joint_limits(self) -> np.ndarray:
        """Joint limits (3, 2) [rad]: rows (lo, hi) for q1, q2, q3 (images of the strokes)."""
        return np.array([self._qlo, self._qhi]).T

    # ------------------------------------------------ scalar fast paths (floats)
    def joint_angle(self, i: int, x: float) -> float:
        """Joint angle q_i [rad] of cylinder ``i`` at rod extension ``x`` [m] (plain floats).

        Outside [0, stroke] the same law of cosines is extrapolated; the cosine is clipped to
        [-1, 1] so the result is always finite.
        """
        a, b, off, s = self._tri[i]
        L = self._l0[i] + x
        c = (a * a + b * b - L * L) / (2.0 * a * b)
        c = 1.0 if c > 1.0 else (-1.0 if c < -1.0 else c)
        q = -off + s * math.acos(c)
        m = self._qmid[i]
        return m + math.remainder(q - m, 2.0 * math.pi)

    def cylinder_position(self, i: int, q: float) -> float:
        """Rod extension x_i [m] of cylinder ``i`` at joint angle ``q`` [rad] (plain floats)."""
        a, b, off, _ = self._tri[i]
        return math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(q + off)) - self._l0[i]

    def transmission(self, i: int, q: float) -> float:
        """Moment arm dx_i/dq_i [m/rad] of cylinder ``i`` at joint angle ``q`` (plain floats).

        Signed: positive when extending the cylinder increases q_i. A cylinder force F [N] gives the
        joint torque F * dx_i/dq_i [N m].
        """
        a, b, off, _ = self._tri[i]
        phi = q + off
        return a * b * math.sin(phi) / math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(phi))

    def transmission_derivative(self, i: int, q: float) -> float:
        """d²x_i/dq_i² [m/rad²] of cylinder ``i`` at joint angle ``q`` (plain floats), so that
        ẍ_i = (dx_i/dq_i) q̈_i + (d²x_i/dq_i²) q̇_i²."""
        a, b, off, _ = self._tri[i]
        phi = q + off
        L = math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(phi))
        r = a * b * math.sin(phi) / L
        return (a * b * math.cos(phi) - r * r) / L

    # ---------------------------------------------------------- vector API
    def joint_angles(self, x_cyl) -> np.ndarray:
        """Joint angles q (3,) [rad] from cylinder positions x_cyl (3,) [m].

        Raises ValueError for a wrong shape or non-finite input.
        """
        x = _vec3("x_cyl", x_cyl)
        return np.array([self.joint_angle(i, float(x[i])) for i in range(3)])

    def cylinder_positions(self, q) -> np.ndarray:
        """Cylinder positions x (3,) [m] from joint angles q (3,) [rad] (not clipped to the stroke).

        Raises ValueError for a wrong shape or non-finite input.
        """
        qq = _vec3("q", q)
        return np.array([self.cylinder_position(i, float(qq[i])) for i in range(3)])

    def joint_jacobian(self, q) -> np.ndarray:
        """Diagonal of d x_cyl / d q (3,) [m/rad]: the cylinders' moment arms (see :meth:`transmission`)."""
        qq = _vec3("q", q)
        return np.array([self.transmission(i, float(qq[i])) for i in range(3)])

    def link_points(self, q) -> np.ndarray:
        """Boom pivot O, arm pin A, tool pin B and tool tip T (4, 2) [m] in base_link."""
        qq = _vec3("q", q)
        pts = [self._o]
        th = 0.0
        x, z = self._o
        for i in range(3):
            th += qq[i]
            x += self._l[i] * math.cos(th)
            z += self._l[i] * math.sin(th)
            pts.append((x, z))
        return np.array(pts)

    def forward_joints(self, q) -> ToolPose:
        """Tool pose from joint angles q (3,) [rad]."""
        qq = _vec3("q", q)
        return self._fk(float(qq[0]), float(qq[1]), float(qq[2]))

    def _fk(self, q1: float, q2: float, q3: float) -> ToolPose:
        q1, q2, q3 = float(q1), float(q2), float(q3)
        l1, l2, l3 = self._l
        t2 = q1 + q2
        t3 = t2 + q3
        x = self._o[0] + l1 * math.cos(q1) + l2 * math.cos(t2) + l3 * math.cos(t3)
        z = self._o[1] + l1 * math.sin(q1) + l2 * math.sin(t2) + l3 * math.sin(t3)
        return ToolPose(x, z, -t3)

    def forward(self, x_cyl) -> ToolPose:
        """Tool pose from cylinder positions x_cyl (3,) [m]."""
        return self._fk(*self.joint_angles(x_cyl))

    def pose_jacobian(self, q) -> np.ndarray:
        """d(x, z, pitch)/dq (3, 3) at joint angles q [m/rad, m/rad, 1]."""
        qq = _vec3("q", q)
        l1, l2, l3 = self._l
        t1 = qq[0]
        t2 = t1 + qq[1]
        t3 = t2 + qq[2]
        s = (l1 * math.sin(t1), l2 * math.sin(t2), l3 * math.sin(t3))
        c = (l1 * math.cos(t1), l2 * math.cos(t2), l3 * math.cos(t3))
        return np.array([
            [-(s[0] + s[1] + s[2]), -(s[1] + s[2]), -s[2]],
            [c[0] + c[1] + c[2], c[1] + c[2], c[2]],
            [-1.0, -1.0, -1.0],
        ])

    def tool_jacobian(self, x_cyl) -> np.ndarray:
        """d(x, z, pitch)/d x_cyl (3, 3) at cylinder positions x_cyl (3,) [m] ([1, 1, rad/m])."""
        q = self.joint_angles(x_cyl)
        return self.pose_jacobian(q) / self.joint_jacobian(q)[np.newaxis, :]

    def tool_twist(self, x_cyl, x_cyl_dot) -> np.ndarray:
        """Tool velocity (ẋ, ż, pitch rate) (3,) [m/s, m/s, rad/s] from cylinder velocities [m/s]."""
        return self.tool_jacobian(x_cyl) @ _vec3("x_cyl_dot", x_cyl_dot)

    def cylinder_velocities(self, x_cyl, tool_twist) -> np.ndarray:
        """Cylinder velocities ẋ_cyl (3,) [m/s] that produce ``tool_twist`` (ẋ, ż, pitch rate)
        [m/s, m/s, rad/s] at cylinder positions x_cyl [m].

        Within the strokes the Jacobian is regular (the arm never straightens and no moment arm
        vanishes); a singular Jacobian (extrapolated positions) falls back to the least-squares
        minimum-norm solution.
        """
        J = self.tool_jacobian(x_cyl)
        v = _vec3("tool_twist", tool_twist)
        try:
            return np.linalg.solve(J, v)
        except np.linalg.LinAlgError:
            return np.linalg.lstsq(J, v, rcond=None)[0]

    # ----------------------------------------------------------------- inverse
    def inverse(self, pose) -> IKResult:
        """Cylinder positions and joint angles that put the tool tip at ``pose``.

        Closed form: the wrist (tool pin) B = T - tool_length * (cos, sin)(-pitch), then the planar
        two-link solution for the boom and arm on the machine's elbow branch (the sign of q2 over
        its range), then q3, then the cylinder positions by the law of cosines.

        If the target is out of reach or needs a joint beyond its stroke, the returned solution is
        the nearest reachable pose: a bounded least-squares search in cylinder space (0 <= x <=
        stroke) of the error (dx, dz, pitch_weight * dpitch), started from the clamped closed-form
        solution and mid-stroke; ``reachable`` is then False and ``reason`` says why.

        Parameters
        ----------
        pose : ToolPose or sequence (x [m], z [m], pitch [rad])

        Returns
        -------
        IKResult

        Raises
        ------
        ValueError
            Wrong length or a NaN/inf entry. Any finite target gives a finite result, never raises.
        """
        tx, tz, tp = (float(v) for v in _vec3("pose", tuple(pose)))
        tp_w = _wrap(tp)
        reasons = []
        l1, l2, l3 = self._l
        th3 = -tp_w
        bx = tx - l3 * math.cos(th3) - self._o[0]
        bz = tz - l3 * math.sin(th3) - self._o[1]
        d2 = bx * bx + bz * bz
        c2 = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        q_guess = None
        if math.isfinite(c2):
            if abs(c2) > 1.0 + LIMIT_TOLERANCE:
                reasons.append("outside workspace (tool pin out of the boom+arm reach)")
            c2 = max(-1.0, min(1.0, c2))
            q2 = self._elbow * math.acos(c2)
            q1 = math.atan2(bz, bx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
            q3 = th3 - q1 - q2
            q = [self._qmid[i] + math.remainder(v - self._qmid[i], 2.0 * math.pi) for i, v in enumerate((q1, q2, q3))]
            q_guess = q
            if not reasons:
                for i in range(3):
                    if not (self._qlo[i] - LIMIT_TOLERANCE <= q[i] <= self._qhi[i] + LIMIT_TOLERANCE):
                        reasons.append(f"{self.names[i]} joint/stroke limit")
                if not reasons:
                    x = np.array([min(max(self.cylinder_position(i, q[i]), 0.0), self._stroke[i]) for i in range(3)])
                    qa = self.joint_angles(x)
                    return IKResult(x, qa, self._fk(*qa), True, "ok")
        else:
            reasons.append("outside workspace (target far out of reach)")
        return self._nearest(tx, tz, tp_w, q_guess, "; ".join(reasons))

    def _nearest(self, tx: float, tz: float, tp: float, q_guess, reason: str) -> IKResult:
        """Nearest reachable pose (bounded least squares in cylinder space)."""
        from scipy.optimize import least_squares  # local: only the fallback needs scipy

        reach = sum(self._l)
        dx, dz = tx - self._o[0], tz - self._o[1]
        dist = math.hypot(dx, dz)
        if not math.isfinite(dist) or dist > FAR_TARGET_FACTOR * reach:
            # pull far targets back radially (hypot may overflow: scale first)
            sc = max(abs(dx), abs(dz))
            ux, uz = dx / sc, dz / sc
            n = math.hypot(ux, uz)
            tx = self._o[0] + FAR_TARGET_FACTOR * reach * ux / n
            tz = self._o[1] + FAR_TARGET_FACTOR * reach * uz / n
        w = self.pitch_weight
        hi = np.array(self._stroke)
        lo = np.zeros(3)

        def resid(x):
            p = self._fk(*(self.joint_angle(i, float(x[i])) for i in range(3)))
            return np.array([p.x - tx, p.z - tz, w * _wrap(p.pitch - tp)])

        def jac(x):
            J = self.tool_jacobian(x)
            J[2] *= w
            return J

        starts = [0.5 * hi]
        if q_guess is not None:
            xg = np.array([self.cylinder_position(i, q_guess[i]) for i in range(3)])
            if np.all(np.isfinite(xg)):
                starts.insert(0, np.clip(xg, lo, hi))
        best = None
        for x0 in starts:
            try:
                sol = least_squares(resid, x0, jac=jac, bounds=(lo, hi), method="trf",
                                    x_scale=hi, xtol=1e-12, ftol=1e-12, gtol=1e-12)
                x = np.clip(sol.x, lo, hi)
                cost = float(np.sum(resid(x) ** 2))
            except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                continue
            if math.isfinite(cost) and (best is None or cost < best[1]):
                best = (x, cost)
        x = best[0] if best is not None else 0.5 * hi
        q = self.joint_angles(x)
        return IKResult(x, q, self._fk(*q), False, reason or "not reachable within the limits")
