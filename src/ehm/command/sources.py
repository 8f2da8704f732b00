"""The setpoint source of a command mode, built from its scenario mapping (no ROS import).

The factory lives apart from :mod:`ehm.command.setpoints` because it imports every source module
(profile, task path, teleop), which themselves import the setpoint definitions: kept there, it closed an
import cycle.
"""

from __future__ import annotations

from typing import Any, Mapping

from ehm.command.profile import ProfileParams, ProfileSource
from ehm.command.setpoints import MODES, SetpointSource
from ehm.command.task_path import TaskPathParams, TaskPathSource
from ehm.command.teleop import TeleopIntegrator, TeleopParams
from ehm.config import from_mapping


def make_setpoint_source(mode: str, params: Mapping[str, Any], kinematics=None) -> SetpointSource:
    """Build the setpoint source of a command mode from its scenario mapping.

    Parameters
    ----------
    mode : {"teleop", "task", "profile"}
        Command mode.
    params : Mapping
        The mode's section of the scenario YAML, converted with :func:`ehm.config.from_mapping` into
        :class:`~ehm.command.teleop.TeleopParams`, :class:`~ehm.command.task_path.TaskPathParams` or
        :class:`~ehm.command.profile.ProfileParams`; the config-key prefix in errors is ``mode``.
    kinematics : ArmKinematics, optional
        Required for "teleop" and "task" (tool pose <-> cylinder positions); ignored for "profile".

    Returns
    -------
    SetpointSource

    Raises
    ------
    ValueError
        Unknown mode, or kinematics missing for a mode that needs it.
    ehm.config.ConfigError
        Invalid parameters (the message names the key); a task path with an unreachable waypoint.
    """
    if mode == "profile":
        return ProfileSource(from_mapping(ProfileParams, params, "profile"))
    if mode in ("task", "teleop"):
        if kinematics is None:
            raise ValueError(f"command mode '{mode}' needs the arm kinematics (kinematics=None given)")
        if mode == "task":
            return TaskPathSource(from_mapping(TaskPathParams, params, "task"), kinematics)
        return TeleopIntegrator(from_mapping(TeleopParams, params, "teleop"), kinematics)
    raise ValueError(f"unknown command mode {mode!r}; expected one of {list(MODES)}")
