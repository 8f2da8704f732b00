"""Task-space path of the tool point, sampled as discrete cylinder setpoints (seed paper §5.3).

A path is a list of timed waypoints (t [s], x [m], z [m], pitch [rad]) of the tool pose in
``base_link``, or the seed paper's square (Fig. 5.6: the tool point drives a square in 12 s, here 4 legs
of ``leg_time`` each). Between waypoints the pose moves on a straight line in task space with either

- ``linear`` timing: constant velocity per leg (velocity jumps at the waypoints), or
- ``smooth`` timing: the 7th-order smooth step per leg (rest at every waypoint, velocity, acceleration
  and jerk continuous).

Each sample runs the inverse kinematics; ẋ_d = J_cyl⁻¹·(ẋ, ż, θ̇) through
``kinematics.cylinder_velocities``. Every waypoint, and the path between them, is checked for
reachability when the source is built, so a bad scenario fails at load time with the waypoint named.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional

import numpy as np

from ehm.command.setpoints import Setpoint, check_positions, check_time
from ehm.command.smoothstep import smoothstep7
from ehm.config import ConfigError

#: Poses checked for reachability along each leg when the source is built (the waypoints themselves
#: are always checked).
REACHABILITY_CHECKS_PER_LEG = 50


def make_pose(x: float, z: float, pitch: float):
    """Build a :class:`ehm.kinematics.ToolPose` (x [m], z [m], pitch [rad])."""
    from ehm.kinematics import ToolPose

    return ToolPose(float(x), float(z), float(pitch))


@dataclass(frozen=True)
class SquarePath:
    """The seed's square of the tool point (a rectangle in general), as 5 waypoints and 4 legs.

    corner_x, corner_z: start corner [m]; side_x, side_z: signed side lengths [m] (the first leg runs along
    x by side_x, the second along z by side_z, then back); pitch: tool pitch held constant [rad];
    leg_time: duration of each leg [s]; t_start: time of the first corner [s].
    """

    corner_x: float
    corner_z: float
    side_x: float
    side_z: float
    pitch: float
    leg_time: float
    t_start: float = 0.0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the offending key."""
        for key in ("corner_x", "corner_z", "pitch"):
            if not np.isfinite(getattr(self, key)):
                raise ValueError(f"'{key}' must be finite, got {getattr(self, key)}")
        if not (np.isfinite(self.side_x) and np.isfinite(self.side_z) and self.side_x != 0.0
                and self.side_z != 0.0):
            raise ValueError(f"'side_x' and 'side_z' must be finite and non-zero [m], got {self.side_x}, {self.side_z}")
        if not self.leg_time > 0:
            raise ValueError(f"'leg_time' must be > 0 [s], got {self.leg_time}")
        if not self.t_start >= 0:
            raise ValueError(f"'t_start' must be >= 0 [s], got {self.t_start}")

    def waypoints(self) -> tuple[tuple[float, float, float, float], ...]:
        """The 5 waypoints (t [s], x [m], z [m], pitch [rad]): corner, +x, +x+z, +z, corner."""
        cx, cz, sx, sz, p, L, t0 = (self.corner_x, self.corner_z, self.side_x, self.side_z, self.pitch,
                                    self.leg_time, self.t_start)
        return ((t0, cx, cz, p), (t0 + L, cx + sx, cz, p), (t0 + 2 * L, cx + sx, cz + sz, p),
                (t0 + 3 * L, cx, cz + sz, p), (t0 + 4 * L, cx, cz, p))


@dataclass(frozen=True)
class TaskPathParams:
    """Parameters of a task path (scenario YAML section ``command.task``).

    interpolation: "linear" or "smooth" timing along each leg; exactly one of
    waypoints: list of [t [s], x [m], z [m], pitch [rad]] with strictly increasing t >= 0, at least 2, or
    square: a :class:`SquarePath`.
    """

    interpolation: Literal["linear", "smooth"]
    waypoints: Optional[tuple[tuple[float, float, float, float], ...]] = None
    square: Optional[SquarePath] = None

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the offending key."""
        if (self.waypoints is None) == (self.square is None):
            raise ValueError("give exactly one of 'waypoints' or 'square'")
        if self.waypoints is not None:
            if len(self.waypoints) < 2:
                raise ValueError(f"'waypoints' needs at least 2 entries, got {len(self.waypoints)}")
            for i, w in enumerate(self.waypoints):
                if len(w) != 4 or not all(np.isfinite(v) for v in w):
                    raise ValueError(f"'waypoints[{i}]' must be 4 finite numbers [t, x, z, pitch], got {w}")
            if not self.waypoints[0][0] >= 0:
                raise ValueError(f"'waypoints[0]' time must be >= 0 [s], got {self.waypoints[0][0]}")
            for i in range(1, len(self.waypoints)):
                if not self.waypoints[i][0] > self.waypoints[i - 1][0]:
                    raise ValueError(f"'waypoints[{i}]' time {self.waypoints[i][0]} s must be after "
                                     f"waypoints[{i - 1}] time {self.waypoints[i - 1][0]} s")

    def resolved_waypoints(self) -> tuple[tuple[float, float, float, float], ...]:
        """The waypoints (t, x, z, pitch), from ``waypoints`` or generated from ``square``."""
        return self.waypoints if self.waypoints is not None else self.square.waypoints()


class TaskPathSource:
    """Setpoint source following a timed task-space path of the tool pose through the IK.

    Parameters
    ----------
    params : TaskPathParams
    kinematics : ArmKinematics
        Provides ``names``, ``inverse(pose) -> IKResult`` and ``cylinder_velocities(x_cyl, twist)``.

    Attributes
    ----------
    names : tuple of str
        Cylinder names of the kinematics.
    times : ndarray, shape (m,)
        Waypoint times [s]; ``duration`` = times[-1].
    poses : ndarray, shape (m, 3)
        Waypoint poses (x [m], z [m], pitch [rad]).

    Raises
    ------
    ehm.config.ConfigError
        Key ``task.waypoints[i]`` (or ``task.square``): waypoint i, or the leg from it to the next one,
        is not reachable; the message gives the IK's reason.
    """

    def __init__(self, params: TaskPathParams, kinematics):
        if not isinstance(params, TaskPathParams):
            raise TypeError(f"params must be a TaskPathParams, got {type(params).__name__}")
        params.validate()
        self.params = params
        self.kinematics = kinematics
        self.names = tuple(kinematics.names)
        wps = np.asarray(params.resolved_waypoints(), dtype=float)
        self.times = wps[:, 0].copy()
        self.poses = wps[:, 1:].copy()
        self.duration = float(self.times[-1])
        self._smooth = params.interpolation == "smooth"
        self._check_reachable()
        self._last = self._solve(self.poses[0], np.zeros(3))

    def _key(self, i: int) -> str:
        if self.params.waypoints is not None:
            return f"task.waypoints[{i}]"
        return "task.square"

    def _check_reachable(self) -> None:
        for i, p in enumerate(self.poses):
            ik = self.kinematics.inverse(make_pose(*p))
            if not ik.reachable:
                raise ConfigError(self._key(i), f"waypoint {i} (x={p[0]:.4g} m, z={p[1]:.4g} m, "
                                                f"pitch={p[2]:.4g} rad) is not reachable: {ik.reason}")
        for i in range(len(self.poses) - 1):
            for s in np.linspace(0.0, 1.0, REACHABILITY_CHECKS_PER_LEG + 2)[1:-1]:
                p = self.poses[i] + s * (self.poses[i + 1] - self.poses[i])
                ik = self.kinematics.inverse(make_pose(*p))
                if not ik.reachable:
                    raise ConfigError(self._key(i), f"the path from waypoint {i} to {i + 1} leaves the "
                                                    f"workspace at x={p[0]:.4g} m, z={p[1]:.4g} m, "
                                                    f"pitch={p[2]:.4g} rad: {ik.reason}")

    def pose_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired tool pose (x, z, pitch) [m, m, rad] and twist (ẋ, ż, θ̇) [m/s, m/s, rad/s] at ``t`` [s].

        Before the first waypoint the pose rests at it, after the last at the last (zero twist). At a
        waypoint time the next leg's (right-hand) velocity is returned.

        Raises
        ------
        ValueError
            If ``t`` is not a finite number.
        """
        t = check_time(t)
        if t < self.times[0]:
            return self.poses[0].copy(), np.zeros(3)
        if t >= self.times[-1]:
            return self.poses[-1].copy(), np.zeros(3)
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        T = self.times[i + 1] - self.times[i]
        tau = (t - self.times[i]) / T
        d = self.poses[i + 1] - self.poses[i]
        if self._smooth:
            s, ds = smoothstep7(tau, 0), smoothstep7(tau, 1) / T
        else:
            s, ds = tau, 1.0 / T
        return self.poses[i] + s * d, d * ds

    def _solve(self, pose: np.ndarray, twist: np.ndarray) -> Setpoint:
        ik = self.kinematics.inverse(make_pose(*pose))
        if not ik.reachable:
            raise ValueError(f"pose {pose} not reachable: {ik.reason}")
        x = np.asarray(ik.cylinder_positions, dtype=float)
        message = ""
        if np.any(twist != 0.0):
            v = np.asarray(self.kinematics.cylinder_velocities(x, twist), dtype=float)
            if v.shape != x.shape or not np.all(np.isfinite(v)):
                v, message = np.zeros_like(x), "cylinder velocities not finite (singular Jacobian); set to 0"
        else:
            v = np.zeros_like(x)
        return Setpoint(self.names, x, v, make_pose(*pose), True, message)

    def reset(self, measured_positions) -> None:
        """Check the measured rod extensions [m] (shape (n,)); the path itself is fixed in time.

        Raises
        ------
        ValueError
            Wrong length or non-finite values.
        """
        check_positions(measured_positions, len(self.names))
        self._last = self._solve(self.poses[0], np.zeros(3))

    def sample(self, t: float) -> Setpoint:
        """Discrete setpoint at time ``t`` [s] since the start of the run.

        Never raises for a finite ``t``: if the IK fails between the checked poses, the last good
        setpoint is held with ``valid=False`` and the reason in ``message``.

        Raises
        ------
        ValueError
            If ``t`` is not a finite number.
        """
        pose, twist = self.pose_at(t)
        try:
            sp = self._solve(pose, twist)
        except ValueError as exc:
            last = self._last
            return Setpoint(self.names, last.position, np.zeros(len(self.names)), last.pose, False,
                            f"holding last setpoint: {exc}")
        self._last = sp
        return sp
