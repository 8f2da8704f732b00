"""The command layer's ``trajectory`` mode: trajectory goals as a setpoint source (no ROS import).

:class:`TrajectoryCommandSource` wraps a :class:`~ehm.command.trajectory_goal.TrajectoryGoalExecutor`
(validation, interpolation, tolerances, stops, e-stop) in the setpoint-source interface the command
layer samples (``reset`` / ``sample``), plus ``observe`` (the measured state, for feedback and
tolerances) and ``set_estop`` (the source holds the measured positions and refuses goals itself, so the
command layer does not stop its clock). Goals come from outside (the command node's action server and
JointTrajectory topic call :attr:`executor` directly) and from the scenario: ``command.trajectory.goals``
lists goals with the run time ``at`` [s] at which each is submitted — on the first command tick at or
after it — so a trajectory scenario runs the same in the offline loop and on the lockstep graph.

Scenario section::

    command:
      mode: trajectory
      trajectory:
        params_file: config/command/trajectory_goal.yaml   # defaults (tolerances, stop deceleration)
        overrides: {goal_time_tolerance: 2.0}              # deep-merged onto its section
        goals:                                             # optional, submitted at their times
          - at: 0.5
            goal: {joint_names: [boom_joint, arm_joint, tilt_joint],
                   points: [{time_from_start: 3.0, positions: [...], velocities: [0, 0, 0]}]}

A goal mapping (also the file format of ``scripts/send_goal.py``) has the fields of
:class:`~ehm.command.trajectory_goal.TrajectoryGoal`: joint_names, points (time_from_start [s],
positions, velocities, accelerations), path_tolerance / goal_tolerance (lists of {name, position,
velocity, acceleration}), goal_time_tolerance [s].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional

import numpy as np

from ehm.command.setpoints import Setpoint, check_positions
from ehm.command.trajectory_goal import (GoalResponse, GoalResult, MotionLimits, TrajectoryGoal,
                                         TrajectoryGoalExecutor, TrajectoryGoalParams)
from ehm.config import ConfigError, deep_merge, from_mapping, load_yaml, resolve_path

#: Default parameter file of the goal executor (section ``trajectory_goal``).
DEFAULT_PARAMS_FILE = "config/command/trajectory_goal.yaml"


@dataclass(frozen=True)
class ScheduledGoal:
    """A goal of the scenario: submitted at run time ``at`` [s] (>= 0)."""

    at: float
    goal: TrajectoryGoal

    def validate(self) -> None:
        if not self.at >= 0.0:
            raise ValueError(f"'at' must be >= 0 [s], got {self.at}")


@dataclass(frozen=True)
class TrajectoryCommandConfig:
    """Section ``command.trajectory`` of a scenario (see the module docstring)."""

    params_file: str = DEFAULT_PARAMS_FILE
    overrides: dict[str, Any] = field(default_factory=dict)
    goals: tuple[ScheduledGoal, ...] = ()
    #: the content of ``params_file`` inline (a resolved, self-contained scenario: ehm.sim.scenario)
    params_data: Optional[dict[str, Any]] = None

    def validate(self) -> None:
        ats = [g.at for g in self.goals]
        if any(b < a for a, b in zip(ats, ats[1:])):
            raise ValueError(f"goals must be listed in the order of their times 'at', got {ats}")

    def executor_params(self) -> TrajectoryGoalParams:
        """The executor's parameters: the ``trajectory_goal`` section of ``params_file`` + ``overrides``."""
        path = self.params_file
        data = self.params_data if self.params_data is not None else load_yaml(resolve_path(path))
        if "trajectory_goal" not in data:
            raise ConfigError("params_file", f"{path} has no section 'trajectory_goal'")
        return from_mapping(TrajectoryGoalParams, deep_merge(data["trajectory_goal"], self.overrides), "overrides")


def resolve_trajectory(section: Mapping[str, Any]) -> dict:
    """The ``command.trajectory`` mapping with its params file's content inline (``params_data``)."""
    import copy

    out = copy.deepcopy(dict(section))
    if out.get("params_data") is None:
        out["params_data"] = load_yaml(resolve_path(out.get("params_file", DEFAULT_PARAMS_FILE)))
    return out


def goal_from_mapping(data: Mapping[str, Any], key: str = "goal") -> TrajectoryGoal:
    """A :class:`TrajectoryGoal` from a goal mapping (ConfigError naming the key if malformed; whether the
    goal can be executed is decided by the executor when it is submitted)."""
    return from_mapping(TrajectoryGoal, data, key)


class TrajectoryCommandSource:
    """Setpoint source of the ``trajectory`` command mode.

    Parameters
    ----------
    executor : TrajectoryGoalExecutor
    goals : sequence of ScheduledGoal
        The scenario's goals, in the order of their times.
    """

    #: The command layer lets this source handle the e-stop (hold, refuse goals) without pausing its clock.
    handles_estop = True

    def __init__(self, executor: TrajectoryGoalExecutor, goals=()):
        self.executor = executor
        self.names = executor.names
        self.goals = tuple(goals)
        self._next = 0
        #: (scheduled goal index, its response) of every scheduled submission since the last take_events()
        self._events: list[tuple[int, GoalResponse]] = []

    def reset(self, measured_positions) -> None:
        self.executor.reset(measured_positions)
        self._next = 0
        self._events = []

    def sample(self, t: float) -> Setpoint:
        """Submit the scheduled goals due at ``t`` [s], then the executor's setpoint at ``t``."""
        while self._next < len(self.goals) and self.goals[self._next].at <= t:
            self._events.append((self._next, self.executor.submit(self.goals[self._next].goal, t)))
            self._next += 1
        return self.executor.sample(t)

    def observe(self, t: float, position, velocity):
        """The measured cylinder state (x [m], ẋ [m/s]) at ``t`` [s]: feedback of the active goal or None."""
        return self.executor.observe(t, position, velocity)

    def set_estop(self, t: float, engaged: bool, measured_positions) -> None:
        self.executor.set_estop(t, engaged, measured_positions)

    def take_results(self) -> list[GoalResult]:
        return self.executor.take_results()

    def take_events(self) -> list[tuple[int, GoalResponse]]:
        out, self._events = self._events, []
        return out


def build_trajectory_source(params: Mapping[str, Any], names, stroke, limits: MotionLimits, kinematics=None,
                            initial_position=None) -> TrajectoryCommandSource:
    """The source of a scenario's ``command.trajectory`` mapping.

    With ``initial_position`` (the cylinders' positions [m] at t = 0) each scheduled goal is checked now,
    submitted to a scratch executor resting where the previous goal ends (the first: at the initial
    position): a goal that would be refused there (unknown names, unreachable points, too fast for the
    planner's bounds) is a ConfigError naming it, before anything runs.
    """
    cfg = from_mapping(TrajectoryCommandConfig, params, "trajectory")
    try:
        exec_params = cfg.executor_params()
    except ConfigError as exc:
        raise ConfigError(f"trajectory.{exc.key}" if exc.key else "trajectory", str(exc).split(": ", 1)[-1]) \
            from exc
    executor = TrajectoryGoalExecutor(exec_params, limits, names, stroke, kinematics)
    if initial_position is not None:
        x = check_positions(initial_position, len(tuple(names)), "initial_position")
        for i, sg in enumerate(cfg.goals):
            scratch = TrajectoryGoalExecutor(exec_params, limits, names, stroke, kinematics)
            scratch.reset(x)
            r = scratch.submit(sg.goal, 0.0)
            if not r.accepted:
                raise ConfigError(f"trajectory.goals[{i}]", f"refused ({r.error_code.name}): {r.error_string}")
            x = np.asarray(scratch.desired_state(scratch.active_end_time)[0], dtype=float)   # its end, at rest
    return TrajectoryCommandSource(executor, cfg.goals)
