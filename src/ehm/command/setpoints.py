"""Discrete cylinder setpoints x_d, ẋ_d of the command layer (seed paper §2, Fig. 2.1).

The command layer turns an operator or task command into *discrete setpoints* of every actuator,
sampled at the command rate (20 Hz in the seed paper); the trajectory planner smooths them. Every
command mode is a :class:`SetpointSource`:

- ``profile``: a 1-D desired trajectory of the single-cylinder rig (:class:`~ehm.command.profile.ProfileSource`);
- ``task``: a task-space path of the tool point through the inverse kinematics
  (:class:`~ehm.command.task_path.TaskPathSource`);
- ``teleop``: an integrated operator twist (:class:`~ehm.command.teleop.TeleopIntegrator`).

:func:`ehm.command.sources.make_setpoint_source` builds one from its scenario mapping. No ROS import here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only
    from ehm.kinematics import ToolPose

#: The command modes understood by :func:`make_setpoint_source`.
MODES = ("teleop", "task", "profile")


@dataclass
class Setpoint:
    """One discrete setpoint of all cylinders at one command tick.

    Attributes
    ----------
    names : tuple of str
        Cylinder names (``("cylinder",)`` for the rig, ``("boom", "arm", "tilt")`` for the arm).
    position : ndarray, shape (n,)
        Desired rod extension x_d [m], measured from fully retracted.
    velocity : ndarray, shape (n,)
        Desired rod velocity ẋ_d [m/s]; zeros when unknown (never NaN).
    pose : ToolPose or None
        Desired tool pose (x [m], z [m], pitch [rad] in ``base_link``), None for the 1-D rig.
    valid : bool
        False when the source could not produce what was asked (e.g. the commanded pose was outside
        the workspace and the setpoint holds the nearest reachable pose); the setpoint itself is still
        safe to use.
    message : str
        Human-readable reason for ``valid=False`` or for a clipping that happened ('' if none).

    Raises
    ------
    ValueError
        If the arrays do not have one finite entry per name.
    """

    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    pose: "ToolPose | None" = None
    valid: bool = True
    message: str = ""

    def __post_init__(self):
        self.names = tuple(self.names)
        self.position = np.atleast_1d(np.asarray(self.position, dtype=float)).copy()
        self.velocity = np.atleast_1d(np.asarray(self.velocity, dtype=float)).copy()
        n = len(self.names)
        for field_name in ("position", "velocity"):
            arr = getattr(self, field_name)
            if arr.shape != (n,):
                raise ValueError(f"Setpoint.{field_name} must have shape ({n},) for names {self.names}, "
                                 f"got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"Setpoint.{field_name} must be finite, got {arr}")


@runtime_checkable
class SetpointSource(Protocol):
    """What the command node and the offline simulator call, whatever the mode.

    ``names`` is the tuple of cylinder names; ``reset(measured_positions)`` (re)starts the source from
    the measured rod extensions [m] (shape (n,)); ``sample(t)`` returns the :class:`Setpoint` at time
    ``t`` [s] since the start of the run (non-decreasing between calls for teleop).
    """

    names: tuple[str, ...]

    def reset(self, measured_positions) -> None: ...

    def sample(self, t: float) -> Setpoint: ...


def check_time(t: Any) -> float:
    """Return ``t`` as a float [s]; raise ValueError for a non-number, NaN or inf."""
    if isinstance(t, bool):
        raise ValueError(f"time must be a number, got {t!r}")
    try:
        tf = float(t)
    except (TypeError, ValueError):
        raise ValueError(f"time must be a number, got {t!r}") from None
    if not np.isfinite(tf):
        raise ValueError(f"time must be finite, got {t!r}")
    return tf


def check_positions(measured_positions: Any, n: int, what: str = "measured_positions") -> np.ndarray:
    """Return ``measured_positions`` as a finite float array of shape (n,) [m]; raise ValueError otherwise."""
    try:
        x = np.atleast_1d(np.asarray(measured_positions, dtype=float)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be numbers, got {measured_positions!r}") from None
    if x.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{what} must be finite, got {x}")
    return x
