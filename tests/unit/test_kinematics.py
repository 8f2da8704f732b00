"""Working-arm kinematics: law of cosines, FK∘IK identity, Jacobians vs finite differences, limits."""

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm import config
from ehm.config import ConfigError
from ehm.kinematics import ArmGeometry, ArmKinematics, IKResult, ToolPose, load_arm

CFG = config.CONFIG_DIR / "machine" / "wheel_loader_arm.yaml"
DESC = load_arm(CFG)
GEO = DESC.geometry
KIN = ArmKinematics(GEO)
STROKE = KIN.stroke
unit = st.floats(0.0, 1.0)
cyl_fractions = st.tuples(unit, unit, unit)


def _rot(v, th):
    c, s = math.cos(th), math.sin(th)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def pins_world(q):
    """Independent oracle: both pins of every cylinder in base_link by chaining the link frames."""
    o = np.array(GEO.boom_pivot, dtype=float)
    th1, th2, th3 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    a = o + _rot((GEO.boom_length, 0.0), th1)
    b = a + _rot((GEO.arm_length, 0.0), th2)
    m = GEO.mounts
    return [
        (np.array(m.boom.parent_pin, dtype=float), o + _rot(m.boom.child_pin, th1)),
        (o + _rot(m.arm.parent_pin, th1), a + _rot(m.arm.child_pin, th2)),
        (a + _rot(m.tilt.parent_pin, th2), b + _rot(m.tilt.child_pin, th3)),
    ]


def cylinder_grid(n):
    axes = [np.linspace(0.0, s, n) for s in STROKE]
    return np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T


# ------------------------------------------------------------------------ config
def test_load_paths_agree_and_cylinders_are_tuple_like():
    g2 = config.load(ArmGeometry, CFG, section="geometry")
    assert g2 == GEO
    boom, arm, tilt = GEO.cylinders
    assert GEO.cylinders[0] is boom and len(GEO.cylinders) == 3
    raw = config.load_yaml(CFG)
    assert boom.bore == raw["cylinders"]["boom"]["bore"] and tilt.stroke == raw["cylinders"]["tilt"]["stroke"]


def _raw_geometry():
    return copy.deepcopy(config.load_yaml(CFG)["geometry"])


def test_config_errors_name_the_key():
    raw = _raw_geometry()
    del raw["arm_length"]
    with pytest.raises(ConfigError, match="arm_length"):
        config.from_mapping(ArmGeometry, raw, "geometry")
    raw = _raw_geometry()
    raw["mounts"]["tilt"]["child_pin"] = [float("nan"), 0.1]
    with pytest.raises(ConfigError, match="mounts.tilt.child_pin"):
        config.from_mapping(ArmGeometry, raw, "geometry")
    raw = _raw_geometry()
    raw["mounts"]["boom"]["colour"] = "red"
    with pytest.raises(ConfigError, match="colour"):
        config.from_mapping(ArmGeometry, raw, "geometry")


def test_geometry_rejects_a_stroke_through_the_collinear_position():
    raw = _raw_geometry()
    raw["cylinders"] = copy.deepcopy(raw["cylinders"])
    raw["cylinders"]["boom"]["stroke"] = 2.0  # L would exceed a + b: moment arm vanishes in the stroke
    with pytest.raises(ConfigError, match="moment arm"):
        config.from_mapping(ArmGeometry, raw, "geometry")


# ------------------------------------------------------------ law of cosines
@settings(deadline=None, max_examples=60)
@given(cyl_fractions)
def test_pin_distance_equals_cylinder_length(f):
    x = np.array(f) * STROKE
    q = KIN.joint_angles(x)
    for i, (p, c) in enumerate(pins_world(q)):
        assert np.linalg.norm(c - p) == pytest.approx(GEO.cylinders[i].retracted_length + x[i], abs=1e-12)


@settings(deadline=None, max_examples=60)
@given(cyl_fractions)
def test_joint_cylinder_maps_are_inverse(f):
    x = np.array(f) * STROKE
    q = KIN.joint_angles(x)
    np.testing.assert_allclose(KIN.cylinder_positions(q), x, atol=1e-12)
    lim = KIN.joint_limits
    assert np.all(q >= lim[:, 0] - 1e-12) and np.all(q <= lim[:, 1] + 1e-12)


def test_extension_direction_matches_config():
    for i, m in enumerate(GEO.mounts):
        q0, q1 = KIN.joint_angle(i, 0.0), KIN.joint_angle(i, STROKE[i])
        assert (q1 > q0) == m.extension_increases_angle


def test_moment_arms_bounded_away_from_zero_over_the_stroke():
    for i in range(3):
        xs = np.linspace(0.0, STROKE[i], 401)
        r = np.array([KIN.transmission(i, KIN.joint_angle(i, x)) for x in xs])
        assert np.all(np.sign(r) == np.sign(r[0]))
        assert np.min(np.abs(r)) >= 0.05  # m/rad
        assert np.min(np.abs(r)) >= 0.3 * np.max(np.abs(r))


# ------------------------------------------------------------------- FK
def test_forward_matches_link_points_and_pitch_sign():
    q = np.array([0.2, -1.0, -0.3])
    pts = KIN.link_points(q)
    pose = KIN.forward_joints(q)
    assert (pose.x, pose.z) == pytest.approx(tuple(pts[3]), abs=1e-12)
    # pitch about +y: positive -> tool x-axis towards -z, i.e. tip below the tool pin
    tip_drop = pts[2][1] - pts[3][1]
    assert tip_drop == pytest.approx(GEO.tool_length * math.sin(pose.pitch), abs=1e-12)
    assert pose.pitch > 0 and tip_drop > 0
    np.testing.assert_allclose(np.diff(pts, axis=0).__pow__(2).sum(axis=1) ** 0.5, GEO.link_lengths, atol=1e-12)


def test_fk_ik_identity_on_dense_grid_of_workspace():
    xs = cylinder_grid(13)  # 2197 poses incl. the stroke ends
    for x in xs:
        pose = KIN.forward(x)
        res = KIN.inverse(pose)
        assert res.reachable, (x, res.reason)
        assert res.reason == "ok"
        np.testing.assert_allclose(res.cylinder_positions, x, atol=1e-9)
        assert np.max(np.abs(np.subtract(res.pose, pose))) < 1e-9
        assert np.all(res.cylinder_positions >= 0) and np.all(res.cylinder_positions <= STROKE)


def test_inverse_accepts_pitch_wrapped_by_two_pi():
    x = 0.5 * STROKE
    p = KIN.forward(x)
    res = KIN.inverse(ToolPose(p.x, p.z, p.pitch + 2 * math.pi))
    assert res.reachable
    np.testing.assert_allclose(res.cylinder_positions, x, atol=1e-9)


# ------------------------------------------------------------- Jacobians
def _fd_tool(x, h=1e-6):
    J = np.zeros((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        J[:, j] = (np.array(KIN.forward(x + e)) - np.array(KIN.forward(x - e))) / (2 * h)
    return J


@settings(deadline=None, max_examples=60)
@given(st.tuples(*[st.floats(0.01, 0.99)] * 3))
def test_tool_jacobian_matches_finite_differences(f):
    x = np.array(f) * STROKE
    np.testing.assert_allclose(KIN.tool_jacobian(x), _fd_tool(x), atol=1e-6)


@settings(deadline=None, max_examples=60)
@given(st.tuples(*[st.floats(0.01, 0.99)] * 3), st.tuples(*[st.floats(-0.2, 0.2)] * 3))
def test_cylinder_velocities_invert_tool_twist(f, twist):
    x = np.array(f) * STROKE
    xd = KIN.cylinder_velocities(x, twist)
    np.testing.assert_allclose(KIN.tool_twist(x, xd), twist, atol=1e-10)


@settings(deadline=None, max_examples=60)
@given(st.tuples(*[st.floats(0.01, 0.99)] * 3))
def test_joint_jacobian_and_its_derivative_match_finite_differences(f):
    q = KIN.joint_angles(np.array(f) * STROKE)
    h = 1e-6
    for i in range(3):
        fd = (KIN.cylinder_position(i, q[i] + h) - KIN.cylinder_position(i, q[i] - h)) / (2 * h)
        assert KIN.joint_jacobian(q)[i] == pytest.approx(fd, abs=1e-8)
        fd2 = (KIN.transmission(i, q[i] + h) - KIN.transmission(i, q[i] - h)) / (2 * h)
        assert KIN.transmission_derivative(i, q[i]) == pytest.approx(fd2, abs=1e-7)


# ------------------------------------------------------- unreachable targets
def _cost(pose, target):
    w = KIN.pitch_weight
    # reduce each angle first: for |pitch| ~ 1e15 the difference itself would lose the fraction of 2π
    dp = math.remainder(math.remainder(pose.pitch, 2 * math.pi) - math.remainder(target[2], 2 * math.pi), 2 * math.pi)
    return (pose.x - target[0]) ** 2 + (pose.z - target[1]) ** 2 + (w * dp) ** 2


def _check_flagged(res, target):
    assert isinstance(res, IKResult)
    assert not res.reachable and res.reason and res.reason != "ok"
    assert np.all(np.isfinite(res.cylinder_positions)) and np.all(np.isfinite(res.pose))
    assert np.all(res.cylinder_positions >= 0) and np.all(res.cylinder_positions <= STROKE)
    achieved = KIN.forward(res.cylinder_positions)
    assert np.max(np.abs(np.subtract(achieved, res.pose))) < 1e-12


@pytest.mark.parametrize("target", [(6.0, 1.0, 0.0), (0.0, 1.0, 0.0), (2.0, 0.5, -2.5), (1.5, -3.0, 1.0)])
def test_unreachable_target_gives_nearest_reachable_pose(target):
    res = KIN.inverse(target)
    _check_flagged(res, target)
    # oracle: no pose of a grid over the whole reachable set is closer than the answer
    best_grid = min(_cost(KIN.forward(x), target) for x in cylinder_grid(9))
    assert _cost(res.pose, target) <= best_grid + 1e-9


@settings(deadline=None, max_examples=25)
@given(st.tuples(st.floats(-1e300, 1e300), st.floats(-1e300, 1e300), st.floats(-1e300, 1e300)))
def test_any_finite_target_gives_finite_flagged_or_exact_result(target):
    res = KIN.inverse(target)
    assert np.all(np.isfinite(res.cylinder_positions)) and np.all(np.isfinite(res.pose))
    assert np.all(res.cylinder_positions >= 0) and np.all(res.cylinder_positions <= STROKE)
    if res.reachable:
        assert _cost(res.pose, target) < 1e-12


@pytest.mark.parametrize("bad", [(float("nan"), 1.0, 0.0), (1.0, float("inf"), 0.0), (1.0, 2.0)])
def test_inverse_rejects_non_finite_or_wrong_length(bad):
    with pytest.raises(ValueError):
        KIN.inverse(bad)


def test_vector_api_rejects_bad_input():
    with pytest.raises(ValueError):
        KIN.joint_angles([0.1, 0.1])
    with pytest.raises(ValueError):
        KIN.forward([0.1, float("nan"), 0.1])
    with pytest.raises(ValueError):
        KIN.cylinder_velocities(0.5 * STROKE, [0.0, 0.0, float("inf")])
