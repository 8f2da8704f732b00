"""Trajectory goals for the command layer: FollowJointTrajectory without ROS (issue 17).

A :class:`TrajectoryGoal` is what a ``ehm_msgs/action/FollowJointTrajectory`` goal (or a
``trajectory_msgs/JointTrajectory`` on a topic) carries: timed points in **cylinder space** (names
``boom``, ``arm``, ``tilt`` — rod extensions [m]) or **joint space** (``boom_joint``, ``arm_joint``,
``tilt_joint`` — angles [rad]), path and goal tolerances and a goal time tolerance. The space is chosen by
the names. :class:`TrajectoryGoalExecutor` is a setpoint source of the command layer (``reset`` /
``sample`` like :mod:`ehm.command.setpoints`' sources) that

1. **validates** a goal on :meth:`~TrajectoryGoalExecutor.submit`: names, finite values, strictly
   increasing times, consistent velocities/accelerations, a last point at rest, tolerances; every point and
   the interpolated path (exact extremes of the polynomials) inside the strokes — joint-space points are
   mapped to their cylinders through the arm kinematics, whose joint limits are the strokes' images — and
   the path's cylinder velocities inside the planner's velocity bounds. A refused goal gets an error code
   and a message that names the point, joint and limit;
2. **interpolates** the goal in its own space (:mod:`ehm.command.spline`: linear / cubic / quintic as
   JointTrajectory users expect), starting from the executor's current desired state, and hands the
   planner cylinder setpoints x_d, ẋ_d at the command ticks (joint space: x = x(q), ẋ = (dx/dq)·q̇);
3. **monitors** the measured state (:meth:`~TrajectoryGoalExecutor.observe`): feedback (desired, actual,
   error = desired − actual in the goal's space); path tolerances while the trajectory runs; goal
   tolerances after its last point, for at most the goal time tolerance; the outcome codes of the action
   (:class:`ErrorCode`);
4. **stops** on cancel, on a path-tolerance violation and before a preempting goal's later start: the
   desired state decelerates from the last measured state (position, velocity) to rest with the
   planner's acceleration bounds scaled by ``stop_deceleration_scale`` — all cylinders with one common
   stop time, so the cylinder velocity vector keeps its direction and the tool leaves the path only to
   second order;
5. refuses goals while the **e-stop** is engaged and aborts the active one when it is engaged.

Clock: every method takes the time t [s] of one clock (sim time in lockstep, the node's clock in real
time), non-decreasing between calls. Inside :class:`ehm.sim.layers.CommandLayer` pass the layer's
``source_time(t)``.

Preemption follows JointTrajectoryController: only one goal is active; a new goal preempts it (result
PREEMPTED) and starts from the desired state at its start time — with its velocity, so position and
velocity stay continuous. Until a later start time the old motion decelerates to rest (as on cancel).
No ROS import.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Literal, Optional

import numpy as np

from ehm.command.setpoints import Setpoint, check_positions, check_time
from ehm.command.spline import PiecewisePolynomial
from ehm.description.names import ARM_JOINT_NAMES

#: Tolerance [m] / [rad] / [m/s] within which a value on a limit still counts as inside it (absorbs the
#: round-off of the polynomial extremes and of the joint <-> cylinder maps at the very end of a stroke).
LIMIT_TOLERANCE = 1e-9
#: Instants per segment (besides the exact extremes of the goal-space polynomial) at which the cylinder
#: velocity of a joint-space goal, (dx/dq)(q(t))·q̇(t), is checked against the planner's bounds. The
#: moment arm dx/dq varies smoothly over a segment, so its product with the exactly bounded q̇ peaks close
#: to a q̇ extreme; 50 samples bound the miss to well below 1 % on the shipped arm (tested).
VELOCITY_SAMPLES_PER_SEGMENT = 50


class ErrorCode(enum.IntEnum):
    """Result codes of ``ehm_msgs/action/FollowJointTrajectory`` (the first six as in control_msgs)."""

    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5
    CANCELED = -6
    PREEMPTED = -7
    ESTOP = -8
    UNREACHABLE = -9


# ------------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class SpaceTolerances:
    """Default tolerances of one space: path_position, goal_position [m or rad]; path_velocity,
    goal_velocity [m/s or rad/s]. > 0 is a tolerance, < 0 means no limit (0 is not allowed here)."""

    path_position: float
    path_velocity: float
    goal_position: float
    goal_velocity: float

    def validate(self) -> None:
        for key in ("path_position", "path_velocity", "goal_position", "goal_velocity"):
            v = getattr(self, key)
            if not math.isfinite(v) or v == 0.0:
                raise ValueError(f"'{key}' must be finite and non-zero (> 0 a tolerance, < 0 no limit), got {v}")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class TrajectoryGoalParams:
    """Parameters of the goal executor (``config/command/trajectory_goal.yaml``, section ``trajectory_goal``).

    cylinder, joint: default tolerances of each space (a goal's 0 means these); goal_time_tolerance:
    default time [s] after the last point within which the goal tolerances must be met (> 0);
    stop_deceleration_scale: fraction (0, 1] of the planner's acceleration bounds used to stop.
    """

    cylinder: SpaceTolerances
    joint: SpaceTolerances
    goal_time_tolerance: float
    stop_deceleration_scale: float

    def validate(self) -> None:
        if not (math.isfinite(self.goal_time_tolerance) and self.goal_time_tolerance > 0):
            raise ValueError(f"'goal_time_tolerance' must be finite and > 0 [s], got {self.goal_time_tolerance}")
        if not (0.0 < self.stop_deceleration_scale <= 1.0):
            raise ValueError(f"'stop_deceleration_scale' must be in (0, 1], got {self.stop_deceleration_scale}")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class MotionLimits:
    """The planner's bounds per cylinder (the scenario's ``planner`` section): v_min < 0 < v_max [m/s],
    a_min < 0 < a_max [m/s²]."""

    v_min: tuple[float, ...]
    v_max: tuple[float, ...]
    a_min: tuple[float, ...]
    a_max: tuple[float, ...]

    def validate(self) -> None:
        n = len(self.v_min)
        for key, sign in (("v_min", -1), ("v_max", 1), ("a_min", -1), ("a_max", 1)):
            vals = getattr(self, key)
            if len(vals) != n or n == 0:
                raise ValueError(f"'{key}' must have {n} entries (one per cylinder), got {len(vals)}")
            if not all(math.isfinite(v) and v * sign > 0 for v in vals):
                raise ValueError(f"'{key}' must be finite and {'< 0' if sign < 0 else '> 0'}, got {list(vals)}")

    def __post_init__(self):
        self.validate()

    @classmethod
    def of(cls, planner) -> "MotionLimits":
        """From any object with v_min, v_max, a_min, a_max sequences (e.g. ``Scenario.planner``)."""
        return cls(*(tuple(float(v) for v in getattr(planner, k)) for k in ("v_min", "v_max", "a_min", "a_max")))


# ------------------------------------------------------------------------------------------------ goals
@dataclass(frozen=True)
class TrajectoryPoint:
    """One point of a goal (trajectory_msgs/JointTrajectoryPoint): time_from_start [s]; positions,
    velocities, accelerations in the goal's space (velocities/accelerations may be empty); effort must
    be empty (the command layer has no effort command)."""

    time_from_start: float
    positions: tuple[float, ...]
    velocities: tuple[float, ...] = ()
    accelerations: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()


@dataclass(frozen=True)
class JointTolerance:
    """Tolerance of one joint/cylinder (as ehm_msgs/JointTolerance): > 0 the tolerance, 0 the executor's
    default, < 0 no limit. acceleration must be <= 0 (accelerations are not measured)."""

    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclass(frozen=True)
class TrajectoryGoal:
    """A FollowJointTrajectory goal without ROS types.

    joint_names: names of one space (see the module docstring); points: the trajectory;
    path_tolerance / goal_tolerance: per name (unnamed ones use the defaults); goal_time_tolerance [s]
    (0 = default); start_time [s] on the executor's clock, None = when accepted (a zero header stamp).
    """

    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPoint, ...]
    path_tolerance: tuple[JointTolerance, ...] = ()
    goal_tolerance: tuple[JointTolerance, ...] = ()
    goal_time_tolerance: float = 0.0
    start_time: Optional[float] = None


@dataclass(frozen=True)
class GoalResponse:
    """Answer to :meth:`TrajectoryGoalExecutor.submit`: accepted (with its goal_id) or refused (code, reason)."""

    accepted: bool
    goal_id: Optional[int]
    error_code: ErrorCode
    error_string: str = ""


@dataclass(frozen=True)
class GoalFeedback:
    """Feedback of the active goal at ``time`` [s], in the goal's space and name order: desired
    (position, velocity, acceleration), actual (position, velocity), error = desired − actual."""

    goal_id: int
    time: float
    joint_names: tuple[str, ...]
    desired_position: np.ndarray
    desired_velocity: np.ndarray
    desired_acceleration: np.ndarray
    actual_position: np.ndarray
    actual_velocity: np.ndarray

    @property
    def error_position(self) -> np.ndarray:
        return self.desired_position - self.actual_position

    @property
    def error_velocity(self) -> np.ndarray:
        return self.desired_velocity - self.actual_velocity


@dataclass(frozen=True)
class GoalResult:
    """How a goal ended: status (the action's terminal state), error code and reason, and the final error
    desired − actual (positions, velocities) in the goal's space at ``time`` [s]."""

    goal_id: int
    status: Literal["succeeded", "aborted", "canceled"]
    error_code: ErrorCode
    error_string: str
    joint_names: tuple[str, ...]
    final_error_position: np.ndarray
    final_error_velocity: np.ndarray
    time: float


class GoalRefused(ValueError):
    """Raised inside validation: a goal is refused with ``code`` and the message."""

    def __init__(self, code: ErrorCode, message: str):
        self.code = code
        super().__init__(message)


# -------------------------------------------------------------------------------------------- spaces
class CylinderSpace:
    """Goal space = cylinder space: rod extensions x [m] in [0, stroke], identity maps."""

    kind = "cylinder"
    unit = "m"

    def __init__(self, names, stroke):
        self.names = tuple(names)
        self.lower = np.zeros(len(self.names))
        self.upper = np.asarray(stroke, dtype=float).copy()

    def to_cylinder(self, p, v, a):
        return np.asarray(p, dtype=float), np.asarray(v, dtype=float), np.asarray(a, dtype=float)

    def from_cylinder(self, x, xd, xdd):
        return np.asarray(x, dtype=float), np.asarray(xd, dtype=float), np.asarray(xdd, dtype=float)

    def describe(self, i: int, value: float) -> str:
        return f"{self.names[i]} = {value:.6g} m is outside its stroke [0, {self.upper[i]:.6g}] m"


class JointSpace:
    """Goal space = the arm's revolute joints q [rad]; each joint maps to its cylinder by the law of
    cosines: x_i = x_i(q_i), ẋ_i = (dx_i/dq_i)·q̇_i, ẍ_i = (dx_i/dq_i)·q̈_i + (d²x_i/dq_i²)·q̇_i²."""

    kind = "joint"
    unit = "rad"

    def __init__(self, kinematics):
        self.kinematics = kinematics
        self.names = ARM_JOINT_NAMES
        lim = kinematics.joint_limits
        self.lower, self.upper = lim[:, 0].copy(), lim[:, 1].copy()

    def to_cylinder(self, q, qd, qdd):
        k = self.kinematics
        x = np.array([k.cylinder_position(i, float(q[i])) for i in range(3)])
        J = np.array([k.transmission(i, float(q[i])) for i in range(3)])
        dJ = np.array([k.transmission_derivative(i, float(q[i])) for i in range(3)])
        qd = np.asarray(qd, dtype=float)
        return x, J * qd, J * np.asarray(qdd, dtype=float) + dJ * qd * qd

    def from_cylinder(self, x, xd, xdd):
        k = self.kinematics
        q = np.array([k.joint_angle(i, float(x[i])) for i in range(3)])
        J = np.array([k.transmission(i, float(q[i])) for i in range(3)])
        dJ = np.array([k.transmission_derivative(i, float(q[i])) for i in range(3)])
        qd = np.asarray(xd, dtype=float) / J
        return q, qd, (np.asarray(xdd, dtype=float) - dJ * qd * qd) / J

    def describe(self, i: int, value: float) -> str:
        x = self.kinematics.cylinder_position(i, float(value))
        cyl = self.kinematics.names[i]
        return (f"{self.names[i]} = {value:.6g} rad is outside its limits [{self.lower[i]:.6g}, "
                f"{self.upper[i]:.6g}] rad (cylinder {cyl} at {x:.6g} m, stroke "
                f"[0, {self.kinematics.stroke[i]:.6g}] m)")


# --------------------------------------------------------------------------- desired-state trajectories
class _Hold:
    """Rest at x [m] (cylinder space)."""

    def __init__(self, x):
        self.x = np.asarray(x, dtype=float).copy()
        self.end_time = -math.inf

    def state(self, t: float):
        z = np.zeros_like(self.x)
        return self.x.copy(), z, z.copy()


class _Stop:
    """Decelerate from (x_c, v_c) at t_c to rest with a common stop time T: v(τ) = v_c (1 − τ/T),
    x(τ) = x_c + v_c (τ − τ²/(2T)), a = −v_c/T; afterwards rest at x_c + v_c T/2 (clipped to the
    strokes, a clipped axis stops there)."""

    def __init__(self, t_c: float, x_c, v_c, T: float, lower, upper):
        self.t_c, self.T = float(t_c), float(T)
        self.x_c, self.v_c = np.asarray(x_c, dtype=float).copy(), np.asarray(v_c, dtype=float).copy()
        self.lower, self.upper = lower, upper
        self.end_time = self.t_c + self.T

    def state(self, t: float):
        tau = min(max(t - self.t_c, 0.0), self.T)
        if self.T > 0.0:
            v = self.v_c * (1.0 - tau / self.T)
            x = self.x_c + self.v_c * (tau - tau * tau / (2.0 * self.T))
            a = -self.v_c / self.T if t < self.end_time else np.zeros_like(self.v_c)
        else:
            x, v, a = self.x_c.copy(), np.zeros_like(self.v_c), np.zeros_like(self.v_c)
        if t >= self.end_time:
            v, a = np.zeros_like(v), np.zeros_like(a)
        clipped = np.clip(x, self.lower, self.upper)
        out = clipped != x
        return clipped, np.where(out, 0.0, v), np.where(out, 0.0, a)


class _GoalMotion:
    """The interpolated goal from t0 on (goal space), mapped to cylinder space in canonical order."""

    def __init__(self, t0: float, spline: PiecewisePolynomial, space, order: np.ndarray):
        self.t0, self.spline, self.space = float(t0), spline, space
        self.order = order            # goal index -> canonical index
        self.inverse = np.argsort(order)   # canonical index -> goal index
        self.end_time = self.t0 + spline.end_time

    def goal_state(self, t: float):
        """(p, v, a) in the goal's name order at time t."""
        return self.spline.evaluate(t - self.t0)

    def state(self, t: float):
        p, v, a = self.goal_state(t)
        x, xd, xdd = self.space.to_cylinder(p[self.inverse], v[self.inverse], a[self.inverse])
        return x, xd, xdd


@dataclass
class _Active:
    goal_id: int
    names: tuple[str, ...]
    space: object
    order: np.ndarray
    motion: _GoalMotion
    before: object
    path_pos: np.ndarray
    path_vel: np.ndarray
    goal_pos: np.ndarray
    goal_vel: np.ndarray
    goal_time: float
    phase: Literal["executing", "canceling"] = "executing"
    stop: Optional[_Stop] = None
    last_error: tuple = field(default_factory=tuple)


# ------------------------------------------------------------------------------------------- executor
class TrajectoryGoalExecutor:
    """Setpoint source that executes FollowJointTrajectory goals (see the module docstring).

    Parameters
    ----------
    params : TrajectoryGoalParams
    limits : MotionLimits
        The planner's bounds (one entry per cylinder).
    names : sequence of str
        Cylinder names in signal order (``("boom", "arm", "tilt")`` or ``("cylinder",)``).
    stroke : sequence of float
        Stroke of each cylinder [m].
    kinematics : ArmKinematics, optional
        The arm's kinematics: enables joint-space goals and the setpoints' tool pose.

    Use: :meth:`reset` once from the measured positions; then per command tick :meth:`sample`; per
    measured state :meth:`observe` (feedback and outcomes); :meth:`submit`, :meth:`cancel`,
    :meth:`set_estop` as events arrive; :meth:`take_results` collects the goals that ended.
    """

    def __init__(self, params: TrajectoryGoalParams, limits: MotionLimits, names, stroke, kinematics=None):
        if not isinstance(params, TrajectoryGoalParams):
            raise TypeError(f"params must be a TrajectoryGoalParams, got {type(params).__name__}")
        if not isinstance(limits, MotionLimits):
            raise TypeError(f"limits must be a MotionLimits, got {type(limits).__name__}")
        self.params = params
        self.limits = limits
        self.names = tuple(names)
        n = len(self.names)
        if len(limits.v_min) != n:
            raise ValueError(f"limits have {len(limits.v_min)} entries for {n} cylinders {self.names}")
        self.stroke = check_positions(stroke, n, "stroke")
        if not np.all(self.stroke > 0):
            raise ValueError(f"stroke must be > 0 [m], got {self.stroke}")
        self.kinematics = kinematics
        if kinematics is not None and tuple(kinematics.names) != self.names:
            raise ValueError(f"kinematics names {tuple(kinematics.names)} differ from {self.names}")
        self._v_lo, self._v_hi = np.array(limits.v_min), np.array(limits.v_max)
        self._a_lo, self._a_hi = np.array(limits.a_min), np.array(limits.a_max)
        self.spaces = {"cylinder": CylinderSpace(self.names, self.stroke)}
        if kinematics is not None:
            self.spaces["joint"] = JointSpace(kinematics)
        self._desired = None
        self._active: Optional[_Active] = None
        self._results: list[GoalResult] = []
        self._estop = False
        self._next_id = 1
        self._t_last: Optional[float] = None
        self._meas: Optional[tuple[np.ndarray, np.ndarray]] = None   # last observed (x, ẋ)

    # -------------------------------------------------------------------------------- state
    @property
    def estop(self) -> bool:
        """True while the e-stop is engaged (goals refused)."""
        return self._estop

    @property
    def active_goal_id(self) -> Optional[int]:
        """Id of the executing or cancelling goal, None when idle."""
        return None if self._active is None else self._active.goal_id

    @property
    def phase(self) -> str:
        """'idle', 'executing' or 'canceling'."""
        return "idle" if self._active is None else self._active.phase

    @property
    def active_end_time(self) -> Optional[float]:
        """Time [s] of the active goal's last point on the executor's clock (None when idle)."""
        return None if self._active is None else self._active.motion.end_time

    def desired_state(self, t: float):
        """Desired cylinder state (x [m], ẋ [m/s], ẍ [m/s²]) at time ``t`` [s]."""
        self._require_reset()
        return self._desired_at(check_time(t))

    def take_results(self) -> list[GoalResult]:
        """The results of the goals that ended since the last call (oldest first)."""
        out, self._results = self._results, []
        return out

    # ------------------------------------------------------------------- setpoint source API
    def reset(self, measured_positions) -> None:
        """Hold the measured rod extensions [m]; any goal is dropped without a result."""
        x = check_positions(measured_positions, len(self.names))
        self._desired = _Hold(np.clip(x, 0.0, self.stroke))
        self._active = None
        self._results = []
        self._t_last = None
        self._meas = None

    def sample(self, t: float) -> Setpoint:
        """The cylinder setpoint (x_d, ẋ_d, tool pose) at time ``t`` [s]."""
        self._require_reset()
        t = self._clock(t)
        x, v, _ = self._desired_at(t)
        pose = self.kinematics.forward(x) if self.kinematics is not None else None
        return Setpoint(self.names, x, v, pose)

    # ------------------------------------------------------------------------------ events
    def submit(self, goal: TrajectoryGoal, t: float) -> GoalResponse:
        """Validate ``goal`` at time ``t`` [s]; if accepted it preempts the active goal (its result
        PREEMPTED) and starts at ``goal.start_time`` (or ``t``)."""
        self._require_reset()
        t = self._clock(t)
        try:
            plan = self._validate(goal, t)
        except GoalRefused as exc:
            return GoalResponse(False, None, exc.code, str(exc))
        except (TypeError, AttributeError, ValueError) as exc:   # fields of the wrong kind altogether
            return GoalResponse(False, None, ErrorCode.INVALID_GOAL, f"malformed goal: {exc}")
        gid = self._next_id
        self._next_id += 1
        if self._active is not None:
            self._finish(t, "aborted", ErrorCode.PREEMPTED, f"preempted by goal {gid}", None)
        before, motion = plan["before"], plan["motion"]
        self._active = _Active(gid, plan["names"], plan["space"], plan["order"], motion, before,
                               *plan["tolerances"], plan["goal_time"])
        self._desired = before
        return GoalResponse(True, gid, ErrorCode.SUCCESSFUL, "")

    def cancel(self, t: float, goal_id: Optional[int] = None) -> bool:
        """Cancel the active goal (or only ``goal_id``): the arm decelerates to rest within the planner's
        bounds; the result (CANCELED) comes from :meth:`observe` once the desired state is at rest.
        Returns False if there is no such goal (or it is cancelling already)."""
        self._require_reset()
        t = self._clock(t)
        a = self._active
        if a is None or a.phase != "executing" or (goal_id is not None and goal_id != a.goal_id):
            return False
        a.stop = self._stop_from(t)
        a.phase = "canceling"
        self._desired = a.stop
        return True

    def set_estop(self, t: float, engaged: bool, measured_positions) -> None:
        """E-stop engaged: the active goal ends (ESTOP), the desired state holds the measured positions
        and goals are refused. Released: hold the measured positions again, goals accepted. A release
        while not engaged changes nothing (a periodically republished e-stop state is harmless)."""
        self._require_reset()
        t = self._clock(t)
        x = check_positions(measured_positions, len(self.names))
        engaged = bool(engaged)
        if not engaged and not self._estop:
            return
        if engaged and self._active is not None:
            self._finish(t, "aborted", ErrorCode.ESTOP, "e-stop engaged", (x, None))
        self._desired = _Hold(np.clip(x, 0.0, self.stroke))
        self._estop = engaged

    def observe(self, t: float, position, velocity) -> Optional[GoalFeedback]:
        """Check the measured cylinder state (x [m], ẋ [m/s]) at time ``t`` [s] against the active goal.

        Returns the feedback of the active goal (None when idle). Outcomes (success, tolerance
        violations, a completed cancel) are queued for :meth:`take_results`.

        Raises
        ------
        ValueError
            Wrong length or non-finite measurements (nothing is checked then).
        """
        self._require_reset()
        t = self._clock(t)
        n = len(self.names)
        x = check_positions(position, n, "position")
        xd = check_positions(velocity, n, "velocity")
        self._meas = (x, xd)
        a = self._active
        if a is None:
            return None
        dp, dv, da = self._goal_space_desired(a, t)
        ap, av, _ = a.space.from_cylinder(x, xd, np.zeros(n))
        ap, av = ap[a.order], av[a.order]
        fb = GoalFeedback(a.goal_id, t, a.names, dp, dv, da, ap, av)
        ep, ev = fb.error_position, fb.error_velocity
        a.last_error = (ep, ev)
        if a.phase == "canceling":
            if t >= a.stop.end_time:
                self._finish(t, "canceled", ErrorCode.CANCELED,
                             f"canceled; at rest since t = {a.stop.end_time:.6g} s", (ep, ev))
            return fb
        if t < a.motion.t0:
            return fb
        if t <= a.motion.end_time:
            bad = self._violations(a.names, ep, ev, a.path_pos, a.path_vel, a.space.unit)
            if bad:
                self._desired = self._stop_from(t)
                self._finish(t, "aborted", ErrorCode.PATH_TOLERANCE_VIOLATED,
                             f"path tolerance violated at t = {t:.6g} s ({t - a.motion.t0:.6g} s into the "
                             f"trajectory): {bad}; stopping", (ep, ev))
            return fb
        bad = self._violations(a.names, ep, ev, a.goal_pos, a.goal_vel, a.space.unit)
        if not bad:
            self._finish(t, "succeeded", ErrorCode.SUCCESSFUL, "", (ep, ev))
        elif t > a.motion.end_time + a.goal_time:
            self._finish(t, "aborted", ErrorCode.GOAL_TOLERANCE_VIOLATED,
                         f"goal tolerance not met {a.goal_time:.6g} s (goal time tolerance) after the last "
                         f"point: {bad}", (ep, ev))
        return fb

    # ---------------------------------------------------------------------------- internals
    def _require_reset(self) -> None:
        if self._desired is None:
            raise RuntimeError("TrajectoryGoalExecutor.reset(measured_positions) must be called first")

    def _clock(self, t) -> float:
        """``t`` as a float; a time before the latest one seen counts as that one (events from another
        callback may carry a slightly older time)."""
        t = check_time(t)
        if self._t_last is not None and t < self._t_last:
            return self._t_last
        self._t_last = t
        return t

    def _desired_at(self, t: float):
        a = self._active
        if a is not None and a.phase == "executing" and t >= a.motion.t0:
            if self._desired is not a.motion:
                self._desired = a.motion
        return self._desired.state(t)

    def _goal_space_desired(self, a: _Active, t: float):
        if a.phase == "executing" and t >= a.motion.t0:
            return a.motion.goal_state(t)
        x, v, acc = self._desired_at(t)
        p, pv, pa = a.space.from_cylinder(x, v, acc)
        return p[a.order], pv[a.order], pa[a.order]

    def _stop_from(self, t: float) -> _Stop:
        """Decelerate to rest from the last measured state (the desired one before any measurement) with
        the scaled acceleration bounds and a common stop time.

        The measured state, not the desired one: a goal is stopped because it should end where the arm
        *is* — after a path-tolerance violation the desired state may be far ahead of the arm (the
        planner lagging an infeasible acceleration), and stopping from it would make the planner first
        catch up with it at its bounds. The planner tracks the measured state to the tracking error."""
        if self._meas is not None:
            x, v = np.clip(self._meas[0], 0.0, self.stroke), self._meas[1]
        else:
            x, v, _ = self._desired_at(t)
        decel = np.where(v > 0.0, -self._a_lo, self._a_hi) * self.params.stop_deceleration_scale
        T = float(np.max(np.abs(v) / decel)) if np.any(v != 0.0) else 0.0
        return _Stop(t, x, v, T, np.zeros(len(self.names)), self.stroke)

    @staticmethod
    def _violations(names, ep, ev, tol_p, tol_v, unit) -> str:
        out = []
        for i, name in enumerate(names):
            if tol_p[i] > 0 and abs(ep[i]) > tol_p[i]:
                out.append(f"{name} position error {ep[i]:.4g} {unit} (tolerance {tol_p[i]:.4g})")
            if tol_v[i] > 0 and abs(ev[i]) > tol_v[i]:
                out.append(f"{name} velocity error {ev[i]:.4g} {unit}/s (tolerance {tol_v[i]:.4g})")
        return "; ".join(out)

    def _finish(self, t: float, status: str, code: ErrorCode, message: str, errors) -> None:
        """End the active goal with a result. ``errors``: (position, velocity) errors in the goal's space;
        None = the last observed ones; (measured cylinder positions, None) = computed from those (the
        velocity error then unknown, NaN) when nothing was observed yet."""
        a = self._active
        nan = np.full(len(a.names), np.nan)
        if errors is None:
            errors = a.last_error if a.last_error else (nan, nan)
        elif errors[1] is None:
            dp, _, _ = self._goal_space_desired(a, t)
            mp, _, _ = a.space.from_cylinder(errors[0], np.zeros(len(self.names)), np.zeros(len(self.names)))
            errors = (dp - mp[a.order], nan)
        self._results.append(GoalResult(a.goal_id, status, code, message, a.names, np.asarray(errors[0]),
                                        np.asarray(errors[1]), t))
        if a.phase == "executing" and t >= a.motion.t0 and self._desired is a.motion and code in (
                ErrorCode.SUCCESSFUL, ErrorCode.GOAL_TOLERANCE_VIOLATED):
            self._desired = _Hold(a.motion.state(a.motion.end_time)[0])
        self._active = None

    # --------------------------------------------------------------------------- validation
    def _space_of(self, names: tuple[str, ...]):
        if not names:
            raise GoalRefused(ErrorCode.INVALID_JOINTS, "no joint names")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise GoalRefused(ErrorCode.INVALID_JOINTS, f"repeated joint names {dup}")
        for space in self.spaces.values():
            known = set(space.names)
            if set(names) & known:
                unknown = [n for n in names if n not in known]
                if unknown:
                    raise GoalRefused(ErrorCode.INVALID_JOINTS, f"names {unknown} are not {space.kind}-space "
                                      f"names {list(space.names)} (one space per goal)")
                missing = [n for n in space.names if n not in names]
                if missing:
                    raise GoalRefused(ErrorCode.INVALID_JOINTS, f"{space.kind}-space goal without {missing} "
                                      f"(every one of {list(space.names)} is needed)")
                return space
        spaces = "; ".join(f"{s.kind} space {list(s.names)}" for s in self.spaces.values())
        raise GoalRefused(ErrorCode.INVALID_JOINTS, f"unknown joint names {list(names)}; expected {spaces}")

    @staticmethod
    def _vector(values, n: int, what: str, allow_empty: bool) -> Optional[np.ndarray]:
        try:
            arr = np.asarray(tuple(values), dtype=float)
        except (TypeError, ValueError):
            raise GoalRefused(ErrorCode.INVALID_GOAL, f"{what} must be numbers, got {values!r}") from None
        if arr.size == 0 and allow_empty:
            return None
        if arr.shape != (n,):
            raise GoalRefused(ErrorCode.INVALID_GOAL, f"{what} has {arr.size} entries, expected {n}")
        if not np.all(np.isfinite(arr)):
            raise GoalRefused(ErrorCode.INVALID_GOAL, f"{what} must be finite, got {arr.tolist()}")
        return arr

    def _points(self, goal: TrajectoryGoal, n: int):
        pts = tuple(goal.points)
        if not pts:
            raise GoalRefused(ErrorCode.INVALID_GOAL, "the trajectory has no points (to stop, cancel the goal)")
        times, P, V, A = [], [], [], []
        for k, pt in enumerate(pts):
            tk = pt.time_from_start
            if isinstance(tk, bool) or not isinstance(tk, (int, float)) or not math.isfinite(tk):
                raise GoalRefused(ErrorCode.INVALID_GOAL, f"point {k}: time_from_start must be a finite number, "
                                  f"got {tk!r}")
            if tk < 0:
                raise GoalRefused(ErrorCode.INVALID_GOAL, f"point {k}: time_from_start {tk} s is negative")
            if times and tk <= times[-1]:
                raise GoalRefused(ErrorCode.INVALID_GOAL, f"point {k}: time_from_start {tk} s is not after point "
                                  f"{k - 1}'s {times[-1]} s (times must increase strictly)")
            times.append(float(tk))
            P.append(self._vector(pt.positions, n, f"point {k}: positions", False))
            V.append(self._vector(pt.velocities, n, f"point {k}: velocities", True))
            A.append(self._vector(pt.accelerations, n, f"point {k}: accelerations", True))
            if len(tuple(pt.effort)):
                raise GoalRefused(ErrorCode.INVALID_GOAL, f"point {k}: effort must be empty (the command layer "
                                  "commands motion, not effort)")
        for what, arrs in (("velocities", V), ("accelerations", A)):
            given = [a is not None for a in arrs]
            if any(given) and not all(given):
                missing = [k for k, g in enumerate(given) if not g]
                raise GoalRefused(ErrorCode.INVALID_GOAL, f"{what} given for some points but not for points "
                                  f"{missing} (give them for all points or none)")
        if A[0] is not None and V[0] is None:
            raise GoalRefused(ErrorCode.INVALID_GOAL, "accelerations need velocities")
        if V[-1] is not None and np.any(V[-1] != 0.0):
            raise GoalRefused(ErrorCode.INVALID_GOAL, f"the last point must be at rest, its velocities are "
                              f"{V[-1].tolist()}")
        kind = "linear" if V[0] is None else ("cubic" if A[0] is None else "quintic")
        return (np.array(times), np.array(P), None if V[0] is None else np.array(V),
                None if A[0] is None else np.array(A), kind)

    def _tolerances(self, goal: TrajectoryGoal, names, space):
        defaults = self.params.cylinder if space.kind == "cylinder" else self.params.joint
        n = len(names)
        out = []
        for which, entries in (("path", goal.path_tolerance), ("goal", goal.goal_tolerance)):
            pos = np.full(n, getattr(defaults, f"{which}_position"))
            vel = np.full(n, getattr(defaults, f"{which}_velocity"))
            seen = set()
            for e in entries:
                if e.name not in names:
                    raise GoalRefused(ErrorCode.INVALID_JOINTS, f"{which}_tolerance names '{e.name}', which is "
                                      f"not a joint of the goal {list(names)}")
                if e.name in seen:
                    raise GoalRefused(ErrorCode.INVALID_GOAL, f"{which}_tolerance names '{e.name}' twice")
                seen.add(e.name)
                vals = []
                for key in ("position", "velocity", "acceleration"):
                    v = getattr(e, key)
                    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                        raise GoalRefused(ErrorCode.INVALID_GOAL, f"{which}_tolerance of '{e.name}': {key} must "
                                          f"be a finite number, got {v!r}")
                    vals.append(float(v))
                if vals[2] > 0:
                    raise GoalRefused(ErrorCode.INVALID_GOAL, f"{which}_tolerance of '{e.name}': acceleration "
                                      f"tolerance {vals[2]} cannot be checked (accelerations are not measured; "
                                      "give 0 or -1)")
                i = names.index(e.name)
                if vals[0] != 0.0:
                    pos[i] = vals[0]
                if vals[1] != 0.0:
                    vel[i] = vals[1]
            out += [pos, vel]
        return tuple(out)

    def _validate(self, goal: TrajectoryGoal, t: float) -> dict:
        if self._estop:
            raise GoalRefused(ErrorCode.ESTOP, "e-stop engaged: goals are refused until it is released")
        if not isinstance(goal, TrajectoryGoal):
            raise GoalRefused(ErrorCode.INVALID_GOAL, f"expected a TrajectoryGoal, got {type(goal).__name__}")
        names = tuple(str(n) for n in goal.joint_names)
        space = self._space_of(names)
        order = np.array([space.names.index(n) for n in names])
        n = len(names)
        times, P, V, A, kind = self._points(goal, n)
        tolerances = self._tolerances(goal, names, space)
        gt = goal.goal_time_tolerance
        if isinstance(gt, bool) or not isinstance(gt, (int, float)) or not math.isfinite(gt) or gt < 0:
            raise GoalRefused(ErrorCode.INVALID_GOAL, f"goal_time_tolerance must be a finite number >= 0 [s], "
                              f"got {gt!r}")
        goal_time = float(gt) if gt > 0 else self.params.goal_time_tolerance
        t0 = t if goal.start_time is None else goal.start_time
        if isinstance(t0, bool) or not isinstance(t0, (int, float)) or not math.isfinite(t0):
            raise GoalRefused(ErrorCode.INVALID_GOAL, f"start_time must be a finite time [s], got {t0!r}")
        t0 = float(t0)
        if t0 + times[-1] < t:
            raise GoalRefused(ErrorCode.OLD_HEADER_TIMESTAMP, f"the trajectory starting at {t0:.6g} s ends at "
                              f"{t0 + times[-1]:.6g} s, before now ({t:.6g} s)")
        t0 = max(t0, t)   # a start time in the past (the trajectory not yet over) starts it now
        lo, hi = space.lower[order], space.upper[order]
        for k in range(len(times)):
            for j in range(n):
                if not (lo[j] - LIMIT_TOLERANCE <= P[k, j] <= hi[j] + LIMIT_TOLERANCE):
                    raise GoalRefused(ErrorCode.UNREACHABLE, f"point {k}: {space.describe(order[j], P[k, j])}")
        # the motion starts from the current desired state; until a later start time it decelerates to rest
        self._desired_at(t)
        before = self._desired if t0 == t else self._stop_from(t)
        s_p, s_v, s_a = space.from_cylinder(*before.state(t0))
        s_p, s_v, s_a = s_p[order], s_v[order], s_a[order]
        labels = [f"point {k}" for k in range(len(times))]
        if times[0] > 0.0:
            labels.insert(0, "the start state")
            times = np.concatenate([[0.0], times])
            P = np.vstack([s_p, P])
            V = None if V is None else np.vstack([s_v, V])
            A = None if A is None else np.vstack([s_a, A])
        spline = PiecewisePolynomial(times, P, V, A, kind)
        self._check_path(spline, space, order, lo, hi, labels)
        motion = _GoalMotion(t0, spline, space, order)
        return {"names": names, "space": space, "order": order, "motion": motion, "before": before,
                "tolerances": tolerances, "goal_time": goal_time}

    def _check_path(self, spline: PiecewisePolynomial, space, order, lo, hi, labels) -> None:
        """Every segment inside the limits (exact extremes) and its cylinder velocities inside the
        planner's bounds (exact in cylinder space; in joint space at the q̇ extremes and
        VELOCITY_SAMPLES_PER_SEGMENT instants)."""
        inv = np.argsort(order)
        for k in range(spline.n_segments):
            seg = f"from {labels[k]} to {labels[k + 1]} ({spline.times[k]:.6g} s to {spline.times[k + 1]:.6g} s)"
            plo, phi = spline.position_range(k)
            for j in range(len(order)):
                for val in (plo[j], phi[j]):
                    if not (lo[j] - LIMIT_TOLERANCE <= val <= hi[j] + LIMIT_TOLERANCE):
                        raise GoalRefused(ErrorCode.UNREACHABLE,
                                          f"the path {seg} leaves the limits: {space.describe(order[j], val)}")
            t_a, t_b = spline.times[k], spline.times[k + 1]
            ts = np.union1d(np.linspace(t_a, t_b, VELOCITY_SAMPLES_PER_SEGMENT + 1), spline.extreme_times(k, 1))
            ts = ts[ts < t_b]   # the segment's end belongs to the next segment (or to the rest after it)
            v_lo, v_hi = np.full(len(order), np.inf), np.full(len(order), -np.inf)
            for tt in ts:
                p, v, a = spline.evaluate(float(tt))
                _, xd, _ = space.to_cylinder(p[inv], v[inv], a[inv])
                v_lo, v_hi = np.minimum(v_lo, xd), np.maximum(v_hi, xd)
            if space.kind == "cylinder":   # the exact range (covers the left end value of a segment too)
                e_lo, e_hi = spline.velocity_range(k)
                v_lo, v_hi = np.minimum(v_lo, e_lo[inv]), np.maximum(v_hi, e_hi[inv])
            for i in range(len(order)):
                over = v_hi[i] > self._v_hi[i] + LIMIT_TOLERANCE
                if over or v_lo[i] < self._v_lo[i] - LIMIT_TOLERANCE:
                    raise GoalRefused(ErrorCode.INVALID_GOAL,
                                      f"the path {seg} needs {self.names[i]} cylinder velocity "
                                      f"{v_hi[i] if over else v_lo[i]:.4g} m/s, outside the planner's bounds "
                                      f"[{self._v_lo[i]:.4g}, {self._v_hi[i]:.4g}] m/s (slow the trajectory down)")
