"""Teleoperation: integrate the operator's tool twist into a desired tool pose and cylinder setpoints.

The operator commands the tool velocity (``/ehm/cmd_vel``: linear.x, linear.z [m/s], angular.y [rad/s]
for the tool pitch). :class:`TeleopIntegrator`

1. rejects non-finite commands (ValueError, the previous command stays in force) and clips each axis to
   its speed limit (absurd magnitudes become the limit, noted in the next setpoint's message);
2. integrates the pose exactly for the piecewise-constant twist between samples, but only up to
   ``timeout`` s after the last command: a silent operator (or a dead link) means *hold the pose*;
3. keeps the pose in the workspace: the target is clipped into the optional ``workspace`` box; if the
   IK flags it unreachable, the IK's nearest reachable pose is used when no axis moves against, beyond
   or without its command, else the commanded axes slide one by one as far as reachable, else the pose
   is held (so a push into a wall stops at most one step short of it and slides along it where the
   other axes allow); the setpoint then has ``valid=False`` and "workspace limit" in its message;
4. returns the cylinder setpoints from the IK and ẋ_d = J⁻¹·(realised twist) from
   ``kinematics.cylinder_velocities``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ehm.command.setpoints import Setpoint, check_positions, check_time
from ehm.command.task_path import make_pose

_AXES = ("x", "z", "pitch")

#: How far [m] / [rad] an axis of a clipped pose may move outside the interval between 0 and its
#: commanded step (absorbs the IK's nearest-pose round-off without letting an uncommanded axis drift).
SLIDE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class WorkspaceBox:
    """Box limits of the tool pose in ``base_link``, on top of the IK's reachability.

    x_min, x_max, z_min, z_max [m]; pitch_min, pitch_max [rad].
    """

    x_min: float
    x_max: float
    z_min: float
    z_max: float
    pitch_min: float
    pitch_max: float

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the offending key."""
        for ax in _AXES:
            lo, hi = getattr(self, f"{ax}_min"), getattr(self, f"{ax}_max")
            if not lo < hi:
                raise ValueError(f"'{ax}_min' ({lo}) must be < '{ax}_max' ({hi})")

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds (x [m], z [m], pitch [rad])."""
        return np.array([self.x_min, self.z_min, self.pitch_min])

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds (x [m], z [m], pitch [rad])."""
        return np.array([self.x_max, self.z_max, self.pitch_max])

    def contains(self, pose: np.ndarray) -> bool:
        """True if (x, z, pitch) lies inside the box (bounds included)."""
        return bool(np.all(pose >= self.lower) and np.all(pose <= self.upper))


@dataclass(frozen=True)
class TeleopParams:
    """Parameters of the teleop integrator (scenario YAML section ``command.teleop``).

    max_speed_x, max_speed_z: tool speed limits [m/s] (> 0); max_pitch_rate: tool pitch-rate limit
    [rad/s] (> 0); timeout: hold the pose when no command came for this long [s] (> 0);
    workspace: optional :class:`WorkspaceBox`.
    """

    max_speed_x: float
    max_speed_z: float
    max_pitch_rate: float
    timeout: float
    workspace: Optional[WorkspaceBox] = None

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the offending key."""
        for key in ("max_speed_x", "max_speed_z", "max_pitch_rate", "timeout"):
            v = getattr(self, key)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"'{key}' must be finite and > 0, got {v}")

    @property
    def limits(self) -> np.ndarray:
        """Per-axis twist limits (ẋ [m/s], ż [m/s], θ̇ [rad/s])."""
        return np.array([self.max_speed_x, self.max_speed_z, self.max_pitch_rate])


class TeleopIntegrator:
    """Tool-twist integrator with speed limits, workspace clipping and a command timeout.

    Parameters
    ----------
    params : TeleopParams
    kinematics : ArmKinematics
        Provides ``names``, ``forward(x_cyl) -> ToolPose``, ``inverse(pose) -> IKResult`` and
        ``cylinder_velocities(x_cyl, twist)``.

    Notes
    -----
    Call :meth:`reset` with the measured cylinder positions before the first :meth:`sample`; it sets the
    desired pose to the measured one (forward kinematics) and clears the command. Times are seconds on
    one clock (sim time or wall clock), non-decreasing.
    """

    def __init__(self, params: TeleopParams, kinematics):
        if not isinstance(params, TeleopParams):
            raise TypeError(f"params must be a TeleopParams, got {type(params).__name__}")
        params.validate()
        self.params = params
        self.kinematics = kinematics
        self.names = tuple(kinematics.names)
        self._limits = params.limits
        self._pose: np.ndarray | None = None
        self._x: np.ndarray | None = None
        self._twist = np.zeros(3)
        self._t_cmd: float | None = None      # time of the last accepted command
        self._t_acc: float | None = None      # integrated up to this time
        self._t_sample: float | None = None   # time of the last sample
        self._pending = np.zeros(3)           # displacement integrated but not yet applied
        self._notes: list[str] = []

    # -- state ------------------------------------------------------------------------------------
    @property
    def pose(self) -> np.ndarray | None:
        """Current desired pose (x [m], z [m], pitch [rad]) or None before :meth:`reset`."""
        return None if self._pose is None else self._pose.copy()

    @property
    def twist(self) -> np.ndarray:
        """Twist in force (after clipping): ẋ [m/s], ż [m/s], θ̇ [rad/s]."""
        return self._twist.copy()

    def reset(self, measured_positions) -> None:
        """Start from the measured cylinder positions [m] (shape (n,)): desired pose := FK, no command.

        If the measured positions are outside the IK's limits (e.g. a sensor reading just beyond the
        stroke), the IK's nearest reachable solution is used instead (noted in the next message). A
        measured pose outside the workspace box is kept; from there the box only lets the pose move
        towards the box (no jump onto its boundary).

        Raises
        ------
        ValueError
            Wrong length or non-finite positions, or a non-finite forward-kinematics pose.
        """
        x = check_positions(measured_positions, len(self.names))
        fk = self.kinematics.forward(x)
        pose = np.array([fk.x, fk.z, fk.pitch], dtype=float)
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"forward kinematics of {x} is not finite: {pose}")
        self._notes = []
        ok, x_ik, near, reason = self._solve(pose)
        if ok and x_ik is not None:
            x = x_ik
        elif x_ik is not None and near is not None:
            self._notes.append(f"measured pose outside the IK limits ({reason}): starting from the nearest "
                               f"reachable pose {np.round(near, 6).tolist()}")
            x, pose = x_ik, near
        self._x, self._pose = x, pose
        self._twist = np.zeros(3)
        self._t_cmd = self._t_acc = self._t_sample = None
        self._pending = np.zeros(3)

    # -- commands ---------------------------------------------------------------------------------
    def _active(self, a: float, b: float) -> float:
        """Time within [a, b] during which the last command is in force (not timed out)."""
        if self._t_cmd is None:
            return 0.0
        end = min(b, self._t_cmd + self.params.timeout)
        return max(0.0, end - max(a, self._t_cmd))

    def _advance(self, t: float) -> None:
        if self._t_acc is None:
            self._t_acc = t
            return
        if t > self._t_acc:
            self._pending += self._twist * self._active(self._t_acc, t)
            self._t_acc = t

    def command(self, t: float, vx: float, vz: float, wy: float) -> None:
        """Store the operator twist received at time ``t`` [s].

        Parameters
        ----------
        t : float
            Receive time [s] on the clock of :meth:`sample` (the node's clock, not the sender's header
            stamp); a time before the last integration point counts as that point.
        vx, vz : float
            Tool velocity along base_link x (forward) and z (up) [m/s].
        wy : float
            Tool pitch rate [rad/s].

        Raises
        ------
        ValueError
            If any value is NaN/inf or not a number; the previous command stays in force (its timeout
            keeps running).
        """
        tf = check_time(t)
        try:
            v = np.array([vx, vz, wy], dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"twist must be numbers, got {(vx, vz, wy)!r}") from None
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"twist must be 3 finite numbers (vx, vz, wy), got {(vx, vz, wy)!r}; "
                             "command rejected, previous command kept")
        if self._t_acc is not None:
            tf = max(tf, self._t_acc)
        self._advance(tf)
        clipped = np.clip(v, -self._limits, self._limits)
        if np.any(clipped != v):
            self._notes.append("speed clipped to limits " + ", ".join(
                f"{ax} {lim:g}" for ax, lim, hit in zip(_AXES, self._limits, clipped != v) if hit))
        self._twist = clipped
        self._t_cmd = tf

    # -- workspace --------------------------------------------------------------------------------
    def _solve(self, pose: np.ndarray):
        """(reachable, x_cyl, nearest pose, reason) of the IK at ``pose``; x_cyl/nearest None if unusable."""
        ik = self.kinematics.inverse(make_pose(*pose))
        x = np.asarray(ik.cylinder_positions, dtype=float)
        if x.shape != (len(self.names),) or not np.all(np.isfinite(x)):
            return False, None, None, str(ik.reason)
        near = None
        if ik.pose is not None:
            near = np.array([ik.pose.x, ik.pose.z, ik.pose.pitch], dtype=float)
            if not np.all(np.isfinite(near)):
                near = None
        return bool(ik.reachable), x, near, str(ik.reason)

    def _in_band(self, pose: np.ndarray, step: np.ndarray) -> bool:
        """True if every axis of ``pose`` moved between 0 and its commanded ``step`` (± SLIDE_TOLERANCE)
        from the current pose, and ``pose`` is inside the (current-pose-extended) workspace box."""
        d = pose - self._pose
        lo = np.minimum(step, 0.0) - SLIDE_TOLERANCE
        hi = np.maximum(step, 0.0) + SLIDE_TOLERANCE
        if not (np.all(d >= lo) and np.all(d <= hi)):
            return False
        if self.params.workspace is None:
            return True
        box_lo, box_hi = self._box_bounds()
        return bool(np.all(pose >= box_lo) and np.all(pose <= box_hi))

    def _box_bounds(self):
        """Workspace box extended to contain the current pose (outside it, move only towards it)."""
        box = self.params.workspace
        return np.minimum(box.lower, self._pose), np.maximum(box.upper, self._pose)

    def _clip_to_workspace(self, target: np.ndarray):
        """Returns (pose, x_cyl, note) for the move from the current pose to ``target`` (note '' if none).

        1. Clip the target into the workspace box; if the IK reaches it, done.
        2. Else take the IK's nearest reachable pose if every axis moved between 0 and its commanded
           step (no axis moves against, beyond or without the command, e.g. no pitch drift while
           sliding along a wall).
        3. Else slide axis by axis (largest step first): keep each single-axis step that is reachable
           (or whose nearest reachable pose passes the same test).
        4. Else hold the current pose.
        """
        goal = target
        notes = []
        if self.params.workspace is not None:
            goal = np.clip(target, *self._box_bounds())
            if np.any(goal != target):
                notes.append("workspace box")
        step = goal - self._pose
        ok, x, near, reason = self._solve(goal)
        if ok and x is not None:
            return goal, x, "; ".join(notes)
        notes.append(f"IK: {reason}")
        if x is not None and near is not None and self._in_band(near, step):
            return near, x, "; ".join(notes)
        pose, x_cur = self._pose.copy(), self._x.copy()
        axes = [k for k in np.argsort(-np.abs(step)) if step[k] != 0.0]
        if len(axes) > 1:
            for k in axes:
                cand = pose.copy()
                cand[k] += step[k]
                ok, x, near, _ = self._solve(cand)
                if x is None:
                    continue
                if ok and self._in_band(cand, step):
                    pose, x_cur = cand, x
                elif near is not None and self._in_band(near, step):
                    pose, x_cur = near, x
        return pose, x_cur, "; ".join(notes)

    # -- sampling ---------------------------------------------------------------------------------
    def sample(self, t: float) -> Setpoint:
        """Integrate up to ``t`` [s] and return the cylinder setpoint of the new desired pose.

        Returns
        -------
        Setpoint
            position from the IK of the desired pose [m], velocity J⁻¹·(realised twist) [m/s] (zeros
            when holding), pose = desired pose; ``valid=False`` with "workspace limit" in ``message``
            when the pose was clipped to the workspace. Messages also report clipped speeds, a
            timed-out command ("hold") and time going backwards.

        Raises
        ------
        RuntimeError
            If :meth:`reset` was not called.
        ValueError
            If ``t`` is not a finite number.
        """
        tf = check_time(t)
        if self._pose is None:
            raise RuntimeError("TeleopIntegrator.reset(measured_positions) must be called before sample()")
        notes, self._notes = self._notes, []
        if self._t_acc is not None and tf < self._t_acc:
            notes.append(f"time went backwards ({tf} < {self._t_acc} s): holding")
            tf = self._t_acc
        self._advance(tf)
        dt = 0.0 if self._t_sample is None else tf - self._t_sample
        self._t_sample = tf
        if (self._t_cmd is not None and tf - self._t_cmd > self.params.timeout
                and np.any(self._twist != 0.0)):
            notes.append(f"no command for {tf - self._t_cmd:.3g} s (timeout {self.params.timeout:g} s): "
                         "holding pose")
            self._twist = np.zeros(3)  # reported once; a new command resumes
        step, self._pending = self._pending, np.zeros(3)
        valid = True
        if np.any(step != 0.0):
            target = self._pose + step
            pose, x, why = self._clip_to_workspace(target)
            if why:
                valid = False
                notes.append(f"workspace limit ({why}): commanded pose {np.round(target, 6).tolist()} "
                             f"not reachable, holding nearest reachable {np.round(pose, 6).tolist()}")
            realised = (pose - self._pose) / dt if dt > 0 else np.zeros(3)
            self._pose, self._x = pose, x
        else:
            realised = np.zeros(3)
        v = np.zeros(len(self.names))
        if np.any(realised != 0.0):
            v = np.asarray(self.kinematics.cylinder_velocities(self._x, realised), dtype=float)
            if v.shape != (len(self.names),) or not np.all(np.isfinite(v)):
                v = np.zeros(len(self.names))
                notes.append("cylinder velocities not finite (singular Jacobian): set to 0")
        return Setpoint(self.names, self._x, v, make_pose(*self._pose), valid, "; ".join(notes))
