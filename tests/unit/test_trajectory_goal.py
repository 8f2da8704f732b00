"""The trajectory-goal executor alone (no plant): validation, interpolation into setpoints, monitoring,
stop profiles, outcomes. The closed-loop behaviour is in test_trajectory_goal_loop.py."""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from ehm.command import trajectory_goal as tg
from ehm.command.trajectory_goal import (ErrorCode, JointTolerance, MotionLimits, TrajectoryGoal,
                                         TrajectoryGoalExecutor, TrajectoryPoint)
from ehm.config import CONFIG_DIR
from ehm.description.names import ARM_JOINT_NAMES
from ehm.kinematics import ArmKinematics, load_arm

from _goal_loop import goal_params

REPO = Path(__file__).resolve().parents[2]
CYL = ("boom", "arm", "tilt")
LIMITS = MotionLimits((-0.08, -0.12, -0.10), (0.08, 0.12, 0.10), (-0.5,) * 3, (0.5,) * 3)
X0 = np.array([0.20, 0.20, 0.15])


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics(load_arm(CONFIG_DIR / "machine" / "wheel_loader_arm.yaml").geometry)


@pytest.fixture
def ex(kin):
    e = TrajectoryGoalExecutor(goal_params(), LIMITS, CYL, kin.stroke, kin)
    e.reset(X0)
    return e


def goal(names=CYL, points=(), **kw):
    return TrajectoryGoal(tuple(names), tuple(points), **kw)


def pt(t, p, v=(), a=(), effort=()):
    return TrajectoryPoint(t, tuple(p), tuple(v), tuple(a), tuple(effort))


def follow(ex, t_end, dt=0.05, t_start=0.0, lag=None):
    """Sample and observe (measured = the setpoint, or a lagged copy) from t_start to t_end; results."""
    out = []
    for t in np.arange(t_start, t_end + 1e-9, dt):
        sp = ex.sample(t)
        x = sp.position if lag is None else lag(t, sp)
        ex.observe(t, x, sp.velocity)
        out += ex.take_results()
    return out


# ----------------------------------------------------------------------------------------- the interface
def test_error_codes_are_the_actions_constants():
    """ErrorCode equals the constants written in FollowJointTrajectory.action (parsed from the text, so
    this runs without ROS; test_interfaces.py compares rclpy's and rosbags' parses)."""
    text = (REPO / "msgs" / "ehm_msgs" / "action" / "FollowJointTrajectory.action").read_text()
    result = text.split("\n---\n")[1]
    consts = dict(re.findall(r"^int32 ([A-Z_]+)=(-?\d+)$", result, flags=re.M))
    assert {k: int(v) for k, v in consts.items()} == {c.name: int(c) for c in ErrorCode}


def test_config_defaults_load_and_are_checked():
    p = goal_params()
    assert p.cylinder.goal_position == 0.001 and p.joint.path_position == 0.03
    with pytest.raises(ValueError, match="stop_deceleration_scale"):
        dataclasses.replace(p, stop_deceleration_scale=1.5)
    with pytest.raises(ValueError, match="path_position"):
        dataclasses.replace(p.cylinder, path_position=0.0)
    with pytest.raises(ValueError, match="v_min"):
        MotionLimits((0.1,), (0.1,), (-1.0,), (1.0,))


# ------------------------------------------------------------------------------------------- bad goals
Q_MID = None


def _q(kin, dq=(0.0, 0.0, 0.0)):
    return tuple(kin.joint_angles(X0) + np.array(dq))


BAD = [
    # (id, goal factory, code, message pattern)
    ("no names", lambda k: goal((), [pt(1, ())]), ErrorCode.INVALID_JOINTS, "no joint names"),
    ("unknown name", lambda k: goal(("boom", "arm", "bucket"), [pt(1, X0)]), ErrorCode.INVALID_JOINTS,
     r"\['bucket'\] are not cylinder-space"),
    ("mixed spaces", lambda k: goal(("boom", "arm_joint", "tilt"), [pt(1, X0)]), ErrorCode.INVALID_JOINTS,
     "one space per goal"),
    ("missing name", lambda k: goal(("boom", "arm"), [pt(1, X0[:2])]), ErrorCode.INVALID_JOINTS,
     r"without \['tilt'\]"),
    ("repeated name", lambda k: goal(("boom", "boom", "tilt"), [pt(1, X0)]), ErrorCode.INVALID_JOINTS,
     "repeated"),
    ("no points", lambda k: goal(CYL, []), ErrorCode.INVALID_GOAL, "no points"),
    ("points not a sequence", lambda k: TrajectoryGoal(CYL, None), ErrorCode.INVALID_GOAL, "malformed goal"),
    ("tolerance not a JointTolerance", lambda k: goal(CYL, [pt(1, X0)], path_tolerance=(0.1,)),
     ErrorCode.INVALID_GOAL, "malformed goal"),
    ("NaN position", lambda k: goal(CYL, [pt(1, (0.2, math.nan, 0.1))]), ErrorCode.INVALID_GOAL,
     "point 0: positions must be finite"),
    ("inf velocity", lambda k: goal(CYL, [pt(1, X0, (0, math.inf, 0))]), ErrorCode.INVALID_GOAL,
     "velocities must be finite"),
    ("short positions", lambda k: goal(CYL, [pt(1, (0.2, 0.2))]), ErrorCode.INVALID_GOAL, "2 entries, expected 3"),
    ("non-numeric", lambda k: goal(CYL, [pt(1, ("a", 0.2, 0.1))]), ErrorCode.INVALID_GOAL, "must be numbers"),
    ("times not increasing", lambda k: goal(CYL, [pt(1, X0), pt(1, X0)]), ErrorCode.INVALID_GOAL,
     "not after point 0"),
    ("negative time", lambda k: goal(CYL, [pt(-1, X0)]), ErrorCode.INVALID_GOAL, "negative"),
    ("NaN time", lambda k: goal(CYL, [pt(math.nan, X0)]), ErrorCode.INVALID_GOAL, "time_from_start"),
    ("velocities for some points", lambda k: goal(CYL, [pt(1, X0, (0, 0, 0)), pt(2, X0)]), ErrorCode.INVALID_GOAL,
     r"not for points \[1\]"),
    ("accelerations without velocities", lambda k: goal(CYL, [pt(1, X0, (), (0, 0, 0))]), ErrorCode.INVALID_GOAL,
     "accelerations need velocities"),
    ("moving at the end", lambda k: goal(CYL, [pt(1, X0, (0.01, 0, 0))]), ErrorCode.INVALID_GOAL,
     "last point must be at rest"),
    ("effort", lambda k: goal(CYL, [pt(1, X0, effort=(1, 1, 1))]), ErrorCode.INVALID_GOAL, "effort must be empty"),
    ("tolerance of an unknown joint", lambda k: goal(CYL, [pt(1, X0)], path_tolerance=(JointTolerance("boom_joint", 0.1),)),
     ErrorCode.INVALID_JOINTS, "not a joint of the goal"),
    ("tolerance named twice", lambda k: goal(CYL, [pt(1, X0)], goal_tolerance=(JointTolerance("arm", 0.1),
                                                                              JointTolerance("arm", 0.2))),
     ErrorCode.INVALID_GOAL, "twice"),
    ("NaN tolerance", lambda k: goal(CYL, [pt(1, X0)], path_tolerance=(JointTolerance("arm", math.nan),)),
     ErrorCode.INVALID_GOAL, "must be a finite number"),
    ("acceleration tolerance", lambda k: goal(CYL, [pt(1, X0)], goal_tolerance=(JointTolerance("arm", 0, 0, 0.1),)),
     ErrorCode.INVALID_GOAL, "accelerations are not measured"),
    ("negative goal time", lambda k: goal(CYL, [pt(1, X0)], goal_time_tolerance=-1.0), ErrorCode.INVALID_GOAL,
     "goal_time_tolerance"),
    ("NaN start time", lambda k: goal(CYL, [pt(1, X0)], start_time=math.nan), ErrorCode.INVALID_GOAL, "start_time"),
    ("old header stamp", lambda k: goal(CYL, [pt(1, X0)], start_time=5.0), ErrorCode.OLD_HEADER_TIMESTAMP,
     "ends at 6 s, before now"),
    ("beyond the stroke", lambda k: goal(CYL, [pt(2, (0.46, 0.2, 0.15))]), ErrorCode.UNREACHABLE,
     r"point 0: boom = 0.46 m is outside its stroke \[0, 0.45\] m"),
    ("below the stroke", lambda k: goal(CYL, [pt(2, (0.2, -0.01, 0.15))]), ErrorCode.UNREACHABLE,
     "arm = -0.01 m is outside"),
    ("joint beyond its limit", lambda k: goal(ARM_JOINT_NAMES, [pt(2, (k.joint_limits[0, 1] + 0.05,) + _q(k)[1:])]),
     ErrorCode.UNREACHABLE, r"boom_joint = 1.010.* rad is outside its limits \[-0.6.*, 0.96.*\] rad \(cylinder boom at 0.458.* m, stroke \[0, 0.45\] m\)"),
    ("cubic overshoot past the stroke between points", lambda k: goal(
        CYL, [pt(5, (0.447, 0.2, 0.15), (0.03, 0, 0)), pt(6, (0.447, 0.2, 0.15), (0, 0, 0))]),
     ErrorCode.UNREACHABLE, r"the path from point 0 to point 1 .* leaves the limits: boom"),
    ("faster than the planner's bound", lambda k: goal(CYL, [pt(0.5, (0.25, 0.2, 0.15))]), ErrorCode.INVALID_GOAL,
     r"from the start state to point 0 .* needs boom cylinder velocity 0.1 m/s, outside the planner's bounds"),
    ("joint goal faster than a bound", lambda k: goal(ARM_JOINT_NAMES, [pt(0.5, _q(k, (0, 0, -0.4)), (0, 0, 0))]),
     ErrorCode.INVALID_GOAL, "needs tilt cylinder velocity"),
]


@pytest.mark.parametrize("make, code, pattern", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_goal_refused_with_code_and_reason(ex, kin, make, code, pattern):
    """Every bad goal is refused with its code and a message naming what is wrong; the executor keeps
    holding where it was (nothing changes)."""
    before = ex.sample(10.0)
    r = ex.submit(make(kin), 10.0)
    assert not r.accepted and r.goal_id is None and r.error_code == code, r
    assert re.search(pattern, r.error_string), r.error_string
    after = ex.sample(10.5)
    assert ex.phase == "idle" and np.array_equal(after.position, before.position)
    assert np.all(after.velocity == 0.0) and ex.take_results() == []


def test_joint_space_goal_refused_without_kinematics():
    """The single-cylinder rig has only its cylinder space."""
    ex = TrajectoryGoalExecutor(goal_params(), MotionLimits((-0.2,), (0.2,), (-1.0,), (1.0,)), ("cylinder",), (0.5,))
    ex.reset([0.05])
    r = ex.submit(goal(("boom_joint",), [pt(1, (0.1,))]), 0.0)
    assert r.error_code == ErrorCode.INVALID_JOINTS and "cylinder space ['cylinder']" in r.error_string
    r = ex.submit(goal(("cylinder",), [pt(1.0, (0.1,), (0.0,))]), 0.0)
    assert r.accepted
    assert follow(ex, 2.5)[0].error_code == ErrorCode.SUCCESSFUL


# ------------------------------------------------------------------------------------- interpolation
def test_cylinder_goal_setpoints_follow_the_hermite_spline(ex):
    """A cubic goal in cylinder space: setpoints equal the Hermite polynomial from the start state,
    through the points, at rest after the last; the goal succeeds when measured = desired."""
    r = ex.submit(goal(CYL, [pt(2.0, (0.25, 0.2, 0.15), (0.01, 0, 0)), pt(4.0, (0.25, 0.25, 0.1), (0, 0, 0))]), 0.0)
    assert r.accepted
    sp = ex.sample(1.0)   # first segment: from (x0, 0) to (0.25, 0.01) in 2 s, evaluated at τ = 1
    T, p0, p1, v1 = 2.0, 0.2, 0.25, 0.01
    h00, h01, h11 = 0.5, 0.5, -0.125   # Hermite basis at τ/T = 1/2: p = h00 p0 + h01 p1 + h11 T v1
    assert sp.position[0] == pytest.approx(h00 * p0 + h01 * p1 + h11 * T * v1, abs=1e-15)
    assert sp.position[1:].tolist() == [0.2, 0.15]
    assert ex.sample(2.0).position.tolist() == pytest.approx([0.25, 0.2, 0.15], abs=1e-15)
    assert ex.sample(2.0).velocity[0] == pytest.approx(0.01, abs=1e-15)
    res = follow(ex, 6.0, t_start=2.0)
    assert [(x.status, x.error_code) for x in res] == [("succeeded", ErrorCode.SUCCESSFUL)]
    assert ex.sample(7.0).position.tolist() == pytest.approx([0.25, 0.25, 0.1], abs=1e-15)


def test_joint_space_goal_maps_through_the_kinematics(ex, kin):
    """Joint-space points given in any name order become cylinder setpoints x(q), ẋ = (dx/dq)·q̇, and
    the setpoint's tool pose is the FK of them."""
    q0 = kin.joint_angles(X0)
    q1 = q0 + np.array([0.1, -0.2, 0.15])
    names = ("tilt_joint", "boom_joint", "arm_joint")
    r = ex.submit(goal(names, [pt(3.0, (q1[2], q1[0], q1[1]), (0, 0, 0))]), 0.0)
    assert r.accepted, r
    for t in (0.7, 1.5, 2.9, 3.5):
        sp = ex.sample(t)
        s = (t / 3.0) if t < 3 else 1.0
        q = q0 + (q1 - q0) * (3 * s * s - 2 * s ** 3)
        qd = (q1 - q0) * (6 * s - 6 * s * s) / 3.0
        np.testing.assert_allclose(sp.position, kin.cylinder_positions(q), atol=1e-12)
        np.testing.assert_allclose(sp.velocity, kin.joint_jacobian(q) * qd, atol=1e-12)
        assert sp.pose == kin.forward(sp.position)
    fb = ex.observe(1.5, ex.sample(1.5).position, ex.sample(1.5).velocity)
    assert fb.joint_names == names
    np.testing.assert_allclose(fb.error_position, 0.0, atol=1e-12)


# --------------------------------------------------------------------------------------- monitoring
def test_path_tolerance_violation_aborts_and_stops(ex):
    """A measured position lagging more than the path tolerance aborts the goal (PATH_TOLERANCE_VIOLATED,
    the joint and its error named) and the desired state brakes to rest within 0.9 × the bounds."""
    r = ex.submit(goal(CYL, [pt(2.0, (0.3, 0.2, 0.15), (0, 0, 0))],
                       path_tolerance=(JointTolerance("boom", 0.002),)), 0.0)
    res = follow(ex, 3.0, dt=0.01, lag=lambda t, sp: sp.position - np.array([min(0.003, 0.01 * t), 0, 0]))
    assert len(res) == 1 and res[0].goal_id == r.goal_id and res[0].status == "aborted"
    assert res[0].error_code == ErrorCode.PATH_TOLERANCE_VIOLATED
    assert re.search(r"boom position error 0.002\d* m \(tolerance 0.002\)", res[0].error_string)
    assert res[0].time == pytest.approx(0.2, abs=0.011)
    _assert_stop_within_bounds(ex, res[0].time, 3.0)


def _assert_stop_within_bounds(ex, t0, t1, scale=0.9):
    ts = np.arange(t0, t1, 0.001)
    V = np.array([ex.desired_state(t)[1] for t in ts])
    A = np.diff(V, axis=0) / 0.001
    lo, hi = np.array(LIMITS.a_min) * scale, np.array(LIMITS.a_max) * scale
    assert np.all(A >= lo - 1e-9) and np.all(A <= hi + 1e-9)
    assert np.all(V[-1] == 0.0)


def test_goal_tolerance_checked_until_the_goal_time(ex):
    """After the last point the goal waits for the goal tolerances at most goal_time_tolerance; a final
    error that does not shrink gives GOAL_TOLERANCE_VIOLATED, one that shrinks in time succeeds."""
    g = goal(CYL, [pt(1.0, (0.2, 0.2, 0.16), (0, 0, 0))], goal_time_tolerance=0.5)
    ex.submit(g, 0.0)
    res = follow(ex, 3.0, dt=0.01, lag=lambda t, sp: sp.position - [0, 0, 0.002])
    assert [x.error_code for x in res] == [ErrorCode.GOAL_TOLERANCE_VIOLATED]
    assert res[0].time == pytest.approx(1.5 + 0.01, abs=1e-9)
    assert "tilt position error 0.002 m (tolerance 0.001)" in res[0].error_string
    np.testing.assert_allclose(res[0].final_error_position, [0, 0, 0.002], atol=1e-12)
    # the same error decaying below 1 mm by 1.3 s succeeds then
    g2 = goal(CYL, [pt(1.0, (0.2, 0.2, 0.15), (0, 0, 0))], goal_time_tolerance=0.5, start_time=3.5)
    ex.submit(g2, 3.1)
    res = follow(ex, 6.0, dt=0.01, t_start=3.1,
                 lag=lambda t, sp: sp.position - [0, 0, 0.002 * min(1.0, max(0.0, 1 - (t - 4.5) / 0.6))])
    assert [x.error_code for x in res] == [ErrorCode.SUCCESSFUL]
    assert 4.5 + 0.3 < res[0].time < 4.5 + 0.5


def test_default_goal_time_comes_from_the_config(ex):
    ex.submit(goal(CYL, [pt(1.0, (0.2, 0.2, 0.16), (0, 0, 0))]), 0.0)
    res = follow(ex, 4.0, dt=0.01, lag=lambda t, sp: sp.position - [0, 0, 0.002])
    assert res[0].error_code == ErrorCode.GOAL_TOLERANCE_VIOLATED
    assert res[0].time == pytest.approx(1.0 + goal_params().goal_time_tolerance + 0.01, abs=1e-9)


def test_no_limit_tolerances_are_not_checked(ex):
    ex.submit(goal(CYL, [pt(1.0, (0.2, 0.2, 0.16), (0, 0, 0))],
                   path_tolerance=tuple(JointTolerance(n, -1, -1) for n in CYL),
                   goal_tolerance=tuple(JointTolerance(n, -1, -1) for n in CYL)), 0.0)
    res = follow(ex, 2.0, dt=0.01, lag=lambda t, sp: sp.position - [0.05, 0.05, 0.05])
    assert [x.error_code for x in res] == [ErrorCode.SUCCESSFUL]


# --------------------------------------------------------------------------- cancel, preemption, e-stop
def test_cancel_brakes_to_rest_then_reports(ex):
    """Cancel mid-motion: the desired state decelerates from the last measured state (x_c, v_c) with a
    common stop time T = max |v_i| / (0.9 a_i), stops at x_c + v_c T / 2, and the result CANCELED comes
    once it is at rest."""
    ex.submit(goal(CYL, [pt(4.0, (0.4, 0.4, 0.25), (0, 0, 0))]), 0.0)
    follow(ex, 2.0)
    x_c, v_c, _ = ex.desired_state(2.0)    # = the measured state observed at 2.0 s
    assert ex.cancel(2.0) and not ex.cancel(2.0)
    T = float(np.max(np.abs(v_c) / (0.9 * 0.5)))
    assert ex.phase == "canceling"
    res = follow(ex, 2.0 + T - 0.01, t_start=2.0, dt=0.01)
    assert res == []
    res = follow(ex, 2.0 + T + 0.05, t_start=2.0 + T, dt=0.01)
    assert [(x.status, x.error_code) for x in res] == [("canceled", ErrorCode.CANCELED)]
    np.testing.assert_allclose(ex.sample(9.0).position, x_c + v_c * T / 2, atol=1e-12)
    _assert_stop_within_bounds(ex, 2.0, 2.0 + T + 0.01)
    assert ex.phase == "idle" and not ex.cancel(9.0)


def test_preemption_is_continuous_and_reports_preempted(ex):
    """A new goal preempts the active one (PREEMPTED) and starts from its desired state with its velocity."""
    a = ex.submit(goal(CYL, [pt(4.0, (0.4, 0.4, 0.25), (0, 0, 0))]), 0.0)
    follow(ex, 1.95)
    before = ex.desired_state(2.0)
    b = ex.submit(goal(CYL, [pt(2.0, (0.3, 0.3, 0.2), (0, 0, 0))]), 2.0)
    assert b.accepted and b.goal_id != a.goal_id
    res = ex.take_results()
    assert [(x.goal_id, x.status, x.error_code) for x in res] == [(a.goal_id, "aborted", ErrorCode.PREEMPTED)]
    assert "preempted by goal" in res[0].error_string
    after = ex.desired_state(2.0)
    np.testing.assert_allclose(after[0], before[0], atol=1e-15)
    np.testing.assert_allclose(after[1], before[1], atol=1e-15)
    res = follow(ex, 6.0, t_start=2.0)
    assert [(x.goal_id, x.error_code) for x in res] == [(b.goal_id, ErrorCode.SUCCESSFUL)]


def test_preemption_with_a_later_start_brakes_until_then(ex):
    ex.submit(goal(CYL, [pt(4.0, (0.4, 0.4, 0.25), (0, 0, 0))]), 0.0)
    follow(ex, 1.95)
    b = ex.submit(goal(CYL, [pt(1.0, (0.35, 0.35, 0.2), (0, 0, 0))], start_time=3.5), 2.0)
    assert b.accepted and [x.error_code for x in ex.take_results()] == [ErrorCode.PREEMPTED]
    _assert_stop_within_bounds(ex, 2.0, 3.49)
    assert ex.desired_state(3.49)[1].tolist() == [0.0, 0.0, 0.0]
    assert [x.error_code for x in follow(ex, 6.0, t_start=2.0)] == [ErrorCode.SUCCESSFUL]


def test_estop_refuses_and_aborts(ex):
    """During e-stop a goal is refused (ESTOP); engaging it aborts the active goal (ESTOP, final error
    from the measured positions) and holds them; after the release goals are accepted again."""
    ex.submit(goal(CYL, [pt(4.0, (0.4, 0.4, 0.25), (0, 0, 0))]), 0.0)
    follow(ex, 1.0)
    x_meas = ex.sample(1.0).position - 0.001
    ex.set_estop(1.0, True, x_meas)
    res = ex.take_results()
    assert [(x.status, x.error_code) for x in res] == [("aborted", ErrorCode.ESTOP)]
    np.testing.assert_allclose(res[0].final_error_position, 0.001, atol=1e-12)
    assert np.isnan(res[0].final_error_velocity).all()
    r = ex.submit(goal(CYL, [pt(1.0, X0, (0, 0, 0))]), 1.5)
    assert not r.accepted and r.error_code == ErrorCode.ESTOP and "e-stop" in r.error_string
    sp = ex.sample(2.0)
    assert sp.position.tolist() == x_meas.tolist() and np.all(sp.velocity == 0)
    ex.set_estop(3.0, False, x_meas)
    r = ex.submit(goal(CYL, [pt(1.0, X0, (0, 0, 0))]), 3.0)
    assert r.accepted
    assert [x.error_code for x in follow(ex, 5.0, t_start=3.0)] == [ErrorCode.SUCCESSFUL]
    # the released state republished (as a latched e-stop topic does) does not move the hold
    ex.set_estop(5.5, False, X0 + 0.01)
    assert ex.sample(6.0).position.tolist() == X0.tolist()


# ------------------------------------------------------------------------------------------ real time
def test_irregular_clock_as_in_real_time(ex):
    """In real time the calls come at jittered wall-clock times, and events may carry a time slightly
    before the last one (another callback): the outcome is the same as on a regular clock, and an older
    time counts as the latest one seen (never an exception)."""
    rng = np.random.default_rng(3)
    g = goal(CYL, [pt(1.5, (0.25, 0.25, 0.1), (0, 0, 0))])
    ex.submit(g, 0.0)
    t, res = 0.0, []
    while t < 3.0 and not res:
        t += rng.uniform(0.001, 0.08)
        sp = ex.sample(t)
        ex.observe(t - rng.uniform(0, 0.002), sp.position, sp.velocity)   # a slightly older stamp
        res += ex.take_results()
    assert [x.error_code for x in res] == [ErrorCode.SUCCESSFUL]
    assert 1.5 < res[0].time < 1.6
    assert ex.submit(g, 0.0).accepted   # a stale time: counted as the latest, the goal starts now


def test_bad_measurements_raise_and_change_nothing(ex):
    ex.submit(goal(CYL, [pt(1.0, (0.25, 0.2, 0.15), (0, 0, 0))]), 0.0)
    for bad in ([0.2, math.nan, 0.1], [0.2, 0.2]):
        with pytest.raises(ValueError):
            ex.observe(0.5, bad, [0, 0, 0])
    assert ex.phase == "executing" and ex.take_results() == []
    with pytest.raises(RuntimeError, match="reset"):
        TrajectoryGoalExecutor(goal_params(), LIMITS, CYL, (0.45, 0.4, 0.3)).sample(0.0)


def test_joint_velocity_check_catches_the_true_peak(kin):
    """The joint-space velocity check (q̇ extremes + VELOCITY_SAMPLES_PER_SEGMENT instants) finds the
    peak cylinder velocity of a joint-space segment to < 1 % of a 20000-sample scan."""
    ex = TrajectoryGoalExecutor(goal_params(), MotionLimits((-1.0,) * 3, (1.0,) * 3, (-1.0,) * 3, (1.0,) * 3),
                                CYL, kin.stroke, kin)
    ex.reset(X0)
    q0 = kin.joint_angles(X0)
    q1 = np.array([kin.joint_limits[0, 1] - 0.01, kin.joint_limits[1, 0] + 0.01, kin.joint_limits[2, 1] - 0.01])
    g = goal(ARM_JOINT_NAMES, [pt(2.0, q1, (0, 0, 0))])
    ts = np.linspace(0, 2, 20001)
    h = [3 * (t / 2) ** 2 - 2 * (t / 2) ** 3 for t in ts]
    hd = [(6 * (t / 2) - 6 * (t / 2) ** 2) / 2 for t in ts]
    xd = np.array([kin.joint_jacobian(q0 + (q1 - q0) * a) * (q1 - q0) * b for a, b in zip(h, hd)])
    peak = np.abs(xd).max(0)
    for i in range(3):
        lim = [1.0] * 3
        lim[i] = 0.99 * peak[i]
        ex2 = TrajectoryGoalExecutor(goal_params(), MotionLimits(tuple(-v for v in lim), tuple(lim), (-1.0,) * 3,
                                                                 (1.0,) * 3), CYL, kin.stroke, kin)
        ex2.reset(X0)
        r = ex2.submit(g, 0.0)
        assert r.error_code == ErrorCode.INVALID_GOAL and CYL[i] in r.error_string, (i, r)
    assert ex.submit(g, 0.0).accepted
    assert tg.VELOCITY_SAMPLES_PER_SEGMENT == 50
