"""Command layer (seed paper §2): discrete cylinder setpoints from a 1-D profile, a task-space path,
teleoperation or trajectory goals (FollowJointTrajectory), plus the keyboard-teleop state machine. Pure
core: no ROS import.
"""

from ehm.command.keyboard import KeyboardParams, KeyboardPublisherParams, KeyboardTeleop
from ehm.command.profile import ProfileParams, ProfileSource
from ehm.command.setpoints import MODES, Setpoint, SetpointSource
from ehm.command.sources import make_setpoint_source
from ehm.command.smoothstep import smoothstep7
from ehm.command.task_path import SquarePath, TaskPathParams, TaskPathSource
from ehm.command.teleop import TeleopIntegrator, TeleopParams, WorkspaceBox
from ehm.command.trajectory_goal import (ErrorCode, GoalFeedback, GoalResponse, GoalResult, JointTolerance,
                                         MotionLimits, TrajectoryGoal, TrajectoryGoalExecutor, TrajectoryGoalParams,
                                         TrajectoryPoint)

__all__ = [
    "MODES", "Setpoint", "SetpointSource", "make_setpoint_source",
    "ProfileParams", "ProfileSource", "smoothstep7",
    "SquarePath", "TaskPathParams", "TaskPathSource",
    "TeleopIntegrator", "TeleopParams", "WorkspaceBox",
    "KeyboardParams", "KeyboardPublisherParams", "KeyboardTeleop",
    "ErrorCode", "GoalFeedback", "GoalResponse", "GoalResult", "JointTolerance", "MotionLimits", "TrajectoryGoal",
    "TrajectoryGoalExecutor", "TrajectoryGoalParams", "TrajectoryPoint",
]
