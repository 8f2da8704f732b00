"""Trajectory goals <-> ROS messages: trajectory_msgs/JointTrajectory, ehm_msgs/action/FollowJointTrajectory
(goal, feedback, result) and the ROS-free types of :mod:`ehm.command.trajectory_goal`. No algorithm here."""

from __future__ import annotations

import math
from typing import Sequence

from builtin_interfaces.msg import Duration
from ehm_msgs.action import FollowJointTrajectory
from ehm_msgs.msg import JointTolerance as JointToleranceMsg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ehm.command.trajectory_goal import (GoalFeedback, GoalResult, JointTolerance, TrajectoryGoal,
                                         TrajectoryPoint)
from ehm.nodes.common import header

NS_PER_S = 1_000_000_000


def duration_s(d) -> float:
    """builtin_interfaces/Duration -> seconds."""
    return int(d.sec) + int(d.nanosec) / NS_PER_S


def duration_msg(seconds: float) -> Duration:
    """Seconds (finite, may be negative) -> builtin_interfaces/Duration (nanosec in [0, 1e9))."""
    ns = int(round(float(seconds) * NS_PER_S))
    return Duration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def trajectory_to_goal(traj: JointTrajectory, start_time, path_tolerance=(), goal_tolerance=(),
                       goal_time_tolerance: float = 0.0) -> TrajectoryGoal:
    """A TrajectoryGoal from a JointTrajectory (values as they are: the executor validates them);
    ``start_time`` [s] on the executor's clock or None (start when accepted)."""
    points = tuple(TrajectoryPoint(duration_s(p.time_from_start), tuple(p.positions), tuple(p.velocities),
                                   tuple(p.accelerations), tuple(p.effort)) for p in traj.points)
    return TrajectoryGoal(tuple(traj.joint_names), points, tuple(path_tolerance), tuple(goal_tolerance),
                          float(goal_time_tolerance), start_time)


def tolerances(msgs) -> tuple[JointTolerance, ...]:
    return tuple(JointTolerance(m.name, float(m.position), float(m.velocity), float(m.acceleration)) for m in msgs)


def action_goal_to_goal(goal, start_time) -> TrajectoryGoal:
    """A TrajectoryGoal from a FollowJointTrajectory.Goal."""
    return trajectory_to_goal(goal.trajectory, start_time, tolerances(goal.path_tolerance),
                              tolerances(goal.goal_tolerance), duration_s(goal.goal_time_tolerance))


def _floats(values) -> list[float]:
    return [float(v) for v in values]


def feedback_msg(ns: int, fb: GoalFeedback):
    """FollowJointTrajectory.Feedback stamped ``ns`` [ns]."""
    m = FollowJointTrajectory.Feedback(header=header(ns), joint_names=list(fb.joint_names))
    t = duration_msg(0.0)
    m.desired = JointTrajectoryPoint(positions=_floats(fb.desired_position), velocities=_floats(fb.desired_velocity),
                                     accelerations=_floats(fb.desired_acceleration), time_from_start=t)
    m.actual = JointTrajectoryPoint(positions=_floats(fb.actual_position), velocities=_floats(fb.actual_velocity),
                                    time_from_start=t)
    m.error = JointTrajectoryPoint(positions=_floats(fb.error_position), velocities=_floats(fb.error_velocity),
                                   time_from_start=t)
    return m


def result_msg(code: int, message: str, names: Sequence[str] = (), error_position=(), error_velocity=()):
    """FollowJointTrajectory.Result (NaN where an error is unknown)."""
    m = FollowJointTrajectory.Result(error_code=int(code), error_string=str(message), joint_names=list(names))
    m.final_error = JointTrajectoryPoint(positions=_floats(error_position), velocities=_floats(error_velocity))
    return m


def result_of(r: GoalResult):
    return result_msg(r.error_code, r.error_string, r.joint_names, r.final_error_position, r.final_error_velocity)


def goal_to_msg(goal: TrajectoryGoal):
    """FollowJointTrajectory.Goal of a TrajectoryGoal (start_time ignored: stamp zero = start when accepted)."""
    traj = JointTrajectory(joint_names=list(goal.joint_names))
    for p in goal.points:
        traj.points.append(JointTrajectoryPoint(positions=_floats(p.positions), velocities=_floats(p.velocities),
                                                accelerations=_floats(p.accelerations), effort=_floats(p.effort),
                                                time_from_start=duration_msg(p.time_from_start)))
    tol = lambda ts: [JointToleranceMsg(name=t.name, position=float(t.position), velocity=float(t.velocity),  # noqa: E731
                                        acceleration=float(t.acceleration)) for t in ts]
    return FollowJointTrajectory.Goal(trajectory=traj, path_tolerance=tol(goal.path_tolerance),
                                      goal_tolerance=tol(goal.goal_tolerance),
                                      goal_time_tolerance=duration_msg(goal.goal_time_tolerance))


def is_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)
