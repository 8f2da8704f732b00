"""Trajectory goals executed by the offline closed loop: the real planner (arm_square's bounds and pump
budget), the lightweight controller (C1) and the working-arm plant (50 kg payload). The executor sees
every measured state (1 kHz) and hands the planner setpoints at 20 Hz, as the command node will.

Timing here is the loop's sim time; the executor is clock-agnostic (test_trajectory_goal.py drives it
on an irregular real-time-like clock), so the same outcomes hold in real-time mode."""

import numpy as np
import pytest

from ehm.command.trajectory_goal import ErrorCode, JointTolerance, TrajectoryGoal, TrajectoryPoint
from ehm.description.names import ARM_JOINT_NAMES

from _goal_loop import GoalLoop

CYL = ("boom", "arm", "tilt")
REST = (0.0, 0.0, 0.0)


@pytest.fixture
def loop():
    lp = GoalLoop()
    lp.run_until(0.2)
    return lp


def _assert_rings_down(loop, t_stop, x_rest=None, atol=0.001):
    """The arm comes to rest after a stop at t_stop: any abrupt change of the planned acceleration (the
    planner is acceleration-, not jerk-limited) rings the boom's lightly damped hydraulic mode (≈ 5 Hz,
    ζ ≈ 0.06, config/control/lightweight.yaml) for a few seconds, so "at rest" is judged 3 s later: the
    velocity envelope has decayed to a third of its first 0.5 s (measured: 58 → 6.6 mm/s after the path
    abort, the worst case here), and the position is within ``atol`` of ``x_rest``."""
    loop.run_until(t_stop + 3.0)
    t, v = loop.trace.arrays("t"), loop.trace.arrays("v")
    first = np.abs(v[(t >= t_stop) & (t < t_stop + 0.5)]).max()
    last = np.abs(v[t >= t_stop + 2.5]).max()
    assert last < max(first / 3.0, 1e-4), (first, last)
    if x_rest is not None:
        np.testing.assert_allclose(loop.measurement.position, x_rest, atol=atol)


def _q0(loop):
    return loop.kinematics.joint_angles(loop.measurement.position)


def test_joint_space_goal_succeeds_within_tolerances(loop):
    """A cubic joint-space goal (two points, 4 s): SUCCESSFUL within the default goal tolerances soon after
    its last point; the path error stays well inside the path tolerance; the planner's bounds hold."""
    q0 = _q0(loop)
    g = TrajectoryGoal(ARM_JOINT_NAMES, (TrajectoryPoint(2.0, tuple(q0 + [0.1, -0.1, 0.1]), REST),
                                         TrajectoryPoint(4.0, tuple(q0 + [0.15, -0.2, 0.0]), REST)))
    r = loop.submit(g)
    assert r.accepted, r
    t0 = loop.t
    res = loop.run_until_result(r.goal_id, t0 + 6.0)
    assert (res.status, res.error_code) == ("succeeded", ErrorCode.SUCCESSFUL)
    assert t0 + 4.0 < res.time < t0 + 4.0 + 1.0
    p = loop.executor.params.joint
    assert np.all(np.abs(res.final_error_position) <= p.goal_position)
    err = np.array([f.error_position for f in loop.trace.feedback])
    assert np.abs(err).max() < 0.5 * p.path_position     # measured: 0.007 rad against 0.03
    assert loop.planned_within_bounds()
    # the arm holds the last point afterwards
    loop.run_until(res.time + 1.0)
    q_end = loop.kinematics.joint_angles(loop.measurement.position)
    np.testing.assert_allclose(q_end, q0 + [0.15, -0.2, 0.0], atol=p.goal_position)


def test_cylinder_space_quintic_goal_succeeds(loop):
    x0 = loop.measurement.position
    pts = (TrajectoryPoint(1.5, tuple(x0 + [0.05, 0.03, -0.02]), (0.02, 0.0, -0.01), REST),
           TrajectoryPoint(3.0, tuple(x0 + [0.08, 0.05, -0.03]), REST, REST))
    r = loop.submit(TrajectoryGoal(CYL, pts))
    assert r.accepted, r
    res = loop.run_until_result(r.goal_id, loop.t + 5.0)
    assert res.error_code == ErrorCode.SUCCESSFUL
    assert np.all(np.abs(res.final_error_position) <= loop.executor.params.cylinder.goal_position)
    assert loop.planned_within_bounds()


def _linear_goal(loop, dx=(-0.12, 0.0, 0.0), T=2.0, **kw):
    """Positions only: linear interpolation, so the velocity jumps from 0 to dx/T at the start and back at
    the end, and the acceleration-bounded planner lags (v²/2a = 3.6 mm at 0.06 m/s, a = 0.5 m/s²)."""
    x0 = loop.measurement.position
    return TrajectoryGoal(CYL, (TrajectoryPoint(T, tuple(x0 + np.array(dx))),), **kw)


def test_path_tolerance_violation_aborts_and_the_arm_comes_to_rest(loop):
    """The planner's lag behind a linear goal (≈ 3.6 mm, physics of its 0.5 m/s² bound) exceeds a 2 mm path
    tolerance: PATH_TOLERANCE_VIOLATED with the cylinder named, then the arm decelerates to rest within
    the planner's bounds."""
    r = loop.submit(_linear_goal(loop, path_tolerance=(JointTolerance("boom", 0.002),)))
    t0 = loop.t
    res = loop.run_until_result(r.goal_id, t0 + 3.0)
    assert (res.status, res.error_code) == ("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED)
    assert "boom position error" in res.error_string and "tolerance 0.002" in res.error_string
    assert res.time < t0 + 0.3          # the lag builds up during the first 0.12 s
    x_abort = loop.trace.x[-1]          # measured when it was aborted: the stop starts there
    _assert_rings_down(loop, res.time, x_abort, atol=0.001)
    assert loop.planned_within_bounds()
    assert loop.executor.phase == "idle"


@pytest.mark.parametrize("goal_time, code", [(0.02, ErrorCode.GOAL_TOLERANCE_VIOLATED), (1.0, ErrorCode.SUCCESSFUL)])
def test_goal_time_tolerance(loop, goal_time, code):
    """The acceleration-bounded planner cannot stop a 0.06 m/s ramp at its end instant: it arrives at least
    v/a = 0.12 s late. 20 ms of goal time tolerance is too little (GOAL_TOLERANCE_VIOLATED, naming the goal
    time), 1 s is enough (SUCCESSFUL)."""
    free = tuple(JointTolerance(n, -1.0) for n in CYL)
    r = loop.submit(_linear_goal(loop, path_tolerance=free, goal_time_tolerance=goal_time))
    t0 = loop.t
    res = loop.run_until_result(r.goal_id, t0 + 4.0)
    assert res.error_code == code, res
    if code == ErrorCode.GOAL_TOLERANCE_VIOLATED:
        assert "0.02 s (goal time tolerance)" in res.error_string and "boom position error" in res.error_string
        assert res.time == pytest.approx(t0 + 2.0 + 0.02, abs=0.0011)
    else:
        assert t0 + 2.0 + 0.12 < res.time < t0 + 3.0
    assert loop.planned_within_bounds()


def test_goal_tolerance_violation(loop):
    """A 0.1 µm goal tolerance is below what C1 reaches in 0.3 s (its boom error decays with kp = 4 1/s from
    a few 0.1 mm, and the boom still moves at ~2 mm/s, i.e. ~2 µm per control period, 0.3 s after the end):
    GOAL_TOLERANCE_VIOLATED, the final error reported and larger than the tolerance."""
    x0 = loop.measurement.position
    g = TrajectoryGoal(CYL, (TrajectoryPoint(2.0, tuple(x0 + [0.05, 0, 0]), REST),),
                       goal_tolerance=(JointTolerance("boom", 1e-7),), goal_time_tolerance=0.3)
    r = loop.submit(g)
    res = loop.run_until_result(r.goal_id, loop.t + 4.0)
    assert res.error_code == ErrorCode.GOAL_TOLERANCE_VIOLATED
    assert abs(res.final_error_position[0]) > 1e-7
    assert "boom position error" in res.error_string


def test_cancel_decelerates_within_bounds_to_rest(loop):
    """Cancel at full speed: the result CANCELED comes once the desired state rests; the arm stops close to
    the braking point x_c + v_c T/2 (x_c, v_c: the last measured state; T = max |v|/(0.9 a)) and the
    planner's bounds hold throughout."""
    x0 = loop.measurement.position
    r = loop.submit(TrajectoryGoal(CYL, (TrajectoryPoint(4.0, tuple(x0 + [-0.2, -0.2, 0.15]), REST),)))
    assert r.accepted, r
    loop.run_until(loop.t + 2.0)
    x_c, v_c = loop.trace.x[-1], loop.trace.v[-1]
    assert np.abs(v_c).max() > 0.05
    T = float(np.max(np.abs(v_c) / (0.9 * 0.5)))
    t_c = loop.t
    assert loop.executor.cancel(t_c)
    res = loop.run_until_result(r.goal_id, t_c + 3.0)
    assert (res.status, res.error_code) == ("canceled", ErrorCode.CANCELED)
    assert res.time == pytest.approx(t_c + T, abs=0.0011)
    _assert_rings_down(loop, res.time, x_c + v_c * T / 2, atol=0.001)
    assert loop.planned_within_bounds()


def test_preemption_hands_over_continuously(loop):
    """Goal B preempts goal A mid-motion: A PREEMPTED, B SUCCESSFUL; the setpoints stay continuous across
    the hand-over (velocity change between command ticks within a_max × 50 ms) and the planner's bounds hold."""
    x0 = loop.measurement.position
    a = loop.submit(TrajectoryGoal(CYL, (TrajectoryPoint(4.0, tuple(x0 + [-0.2, -0.2, 0.15]), REST),)))
    loop.run_until(loop.t + 1.5)
    t_b = loop.t
    b = loop.submit(TrajectoryGoal(CYL, (TrajectoryPoint(3.0, tuple(x0 + [-0.1, -0.05, 0.0]), REST),)))
    assert b.accepted
    res_b = loop.run_until_result(b.goal_id, t_b + 5.0)
    res_a = loop.result(a.goal_id)
    assert (res_a.status, res_a.error_code, res_a.time) == ("aborted", ErrorCode.PREEMPTED, t_b)
    assert res_b.error_code == ErrorCode.SUCCESSFUL
    tc, vd = loop.trace.arrays("t_cmd"), loop.trace.arrays("vd")
    around = (tc > t_b - 0.2) & (tc < t_b + 0.2)
    dv = np.abs(np.diff(vd[around], axis=0))
    assert dv.max() <= 0.5 * 0.05 + 1e-9
    assert loop.planned_within_bounds()


def test_estop_aborts_refuses_and_resumes_without_a_jump(loop):
    """E-stop during a goal: ESTOP result, the arm stops (valves neutral); a goal during the e-stop is
    refused (ESTOP); after the release the executor holds the measured position (no jump) and a new goal
    succeeds."""
    x0 = loop.measurement.position
    g = TrajectoryGoal(CYL, (TrajectoryPoint(4.0, tuple(x0 + [-0.2, -0.2, 0.15]), REST),))
    a = loop.submit(g)
    loop.run_until(loop.t + 1.5)
    loop.set_estop(True)
    loop.step()
    res = loop.result(a.goal_id)
    assert (res.status, res.error_code) == ("aborted", ErrorCode.ESTOP)
    r = loop.submit(g)
    assert (r.accepted, r.error_code) == (False, ErrorCode.ESTOP)
    t_e = loop.t
    _assert_rings_down(loop, t_e)       # neutral valves: the oil columns ring, then the arm stands still
    x_rel = loop.measurement.position
    loop.set_estop(False)
    loop.run_until(loop.t + 0.05)           # up to and including the next command tick
    np.testing.assert_array_equal(loop.trace.arrays("xd")[-1], x_rel)
    b = loop.submit(TrajectoryGoal(CYL, (TrajectoryPoint(2.0, tuple(x_rel + [-0.03, -0.03, 0.03]), REST),)))
    assert b.accepted
    assert loop.run_until_result(b.goal_id, loop.t + 4.0).error_code == ErrorCode.SUCCESSFUL
