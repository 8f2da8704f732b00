"""A small nonlinear 3-cylinder kinematics used as the oracle for the command-layer tests.

It follows the ehm.kinematics contract (names, forward, inverse -> IKResult-like, tool_jacobian,
cylinder_velocities) with closed forms, so the task-path and teleop tests do not depend on the wheel
loader geometry:

    x = X0 + x1 + C·x2²,   z = Z0 + x2,   pitch = x3 − x2,   0 <= x_i <= STROKE.

The tests in this file check that the fake itself is consistent (FK∘IK = id, Jacobian = finite
differences), so the other tests can trust it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm.kinematics import ToolPose

X0, Z0, C, STROKE = 1.0, 0.2, 0.8, 0.5
TOL = 1e-9  # round-off tolerance at the stroke ends [m]


@dataclass
class FakeIK:
    cylinder_positions: np.ndarray
    joint_angles: np.ndarray
    pose: ToolPose
    reachable: bool
    reason: str


class FakeKinematics:
    names = ("boom", "arm", "tilt")

    def __init__(self):
        self.inverse_calls = 0

    def forward(self, x):
        x = np.asarray(x, dtype=float)
        return ToolPose(X0 + x[0] + C * x[1] ** 2, Z0 + x[1], x[2] - x[1])

    def inverse(self, pose):
        self.inverse_calls += 1
        x2 = pose.z - Z0
        x1 = pose.x - X0 - C * x2 ** 2
        x3 = pose.pitch + x2
        x = np.array([x1, x2, x3])
        ok = bool(np.all(x >= -TOL) and np.all(x <= STROKE + TOL))
        if ok:
            return FakeIK(np.clip(x, 0.0, STROKE), np.zeros(3), ToolPose(pose.x, pose.z, pose.pitch), True, "ok")
        xc = np.clip(x, 0.0, STROKE)  # a reachable (not necessarily the nearest) pose, like a poor local IK
        return FakeIK(xc, np.zeros(3), self.forward(xc), False, f"stroke exceeded: {x}")

    def tool_jacobian(self, x):
        return np.array([[1.0, 2 * C * x[1], 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 1.0]])

    def cylinder_velocities(self, x, twist):
        return np.linalg.solve(self.tool_jacobian(np.asarray(x, dtype=float)), np.asarray(twist, dtype=float))


def pose_vec(p) -> np.ndarray:
    return np.array([p.x, p.z, p.pitch])


inside = st.floats(0.0, STROKE)


@settings(deadline=None, max_examples=50)
@given(st.tuples(inside, inside, inside))
def test_fake_inverse_inverts_forward(x):
    kin = FakeKinematics()
    ik = kin.inverse(kin.forward(x))
    assert ik.reachable
    np.testing.assert_allclose(ik.cylinder_positions, x, atol=1e-12)


@settings(deadline=None, max_examples=30)
@given(st.tuples(inside, inside, inside))
def test_fake_jacobian_matches_finite_differences(x):
    kin = FakeKinematics()
    x = np.array(x)
    h = 1e-6
    fd = np.column_stack([(pose_vec(kin.forward(x + h * e)) - pose_vec(kin.forward(x - h * e))) / (2 * h)
                          for e in np.eye(3)])
    np.testing.assert_allclose(kin.tool_jacobian(x), fd, atol=1e-6)


def test_fake_flags_outside_stroke():
    kin = FakeKinematics()
    ik = kin.inverse(ToolPose(X0 + 5.0, Z0 + 0.1, 0.0))
    assert not ik.reachable
    assert kin.inverse(ik.pose).reachable
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(kin.tool_jacobian([0, 0.3, 0]), np.eye(3))
