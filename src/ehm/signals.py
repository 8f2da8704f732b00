"""Plain-data signals exchanged between the cores (no ROS import).

They mirror the ROS messages of docs/design.md so that nodes only copy fields, and the offline loop
(``ehm.sim``) passes the very same objects between the same core classes. All arrays are float64
numpy arrays with one entry per cylinder, SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _arr(x) -> np.ndarray:
    return np.atleast_1d(np.asarray(x, dtype=float)).copy()


@dataclass
class PlannedSample:
    """One planner output sample x_p, ẋ_p, ẍ_p [m, m/s, m/s²] and the bounds in force for it."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    velocity_min: np.ndarray
    velocity_max: np.ndarray
    acceleration_min: np.ndarray
    acceleration_max: np.ndarray

    def __post_init__(self):
        for name in ("position", "velocity", "acceleration", "velocity_min", "velocity_max",
                     "acceleration_min", "acceleration_max"):
            setattr(self, name, _arr(getattr(self, name)))


@dataclass
class Reference:
    """Reference handed to a motion controller at one control tick: x_r, ẋ_r, ẍ_r [m, m/s, m/s²]."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self):
        self.position = _arr(self.position)
        self.velocity = _arr(self.velocity)
        self.acceleration = _arr(self.acceleration)


@dataclass
class CylinderMeasurement:
    """Sensor readings of the actuation layer at one instant.

    position x [m] (rod extension from fully retracted), velocity ẋ [m/s], head/rod chamber
    pressures P1/P2 [Pa], head/rod port flows [m³/s] (into head, out of rod positive), supply and
    tank pressure [Pa] (for a load-sensing circuit the supply is the pump pressure).
    """

    position: np.ndarray
    velocity: np.ndarray
    head_pressure: np.ndarray
    rod_pressure: np.ndarray
    head_flow: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rod_flow: np.ndarray = field(default_factory=lambda: np.zeros(0))
    supply_pressure: float = 0.0
    tank_pressure: float = 0.0
    pump_flow: float = 0.0
    load_sensing_pressure: float = 0.0

    def __post_init__(self):
        for name in ("position", "velocity", "head_pressure", "rod_pressure", "head_flow", "rod_flow"):
            setattr(self, name, _arr(getattr(self, name)))
        n = self.position.size
        for name in ("head_flow", "rod_flow"):
            if getattr(self, name).size == 0:
                setattr(self, name, np.zeros(n))


@dataclass
class ControlOutput:
    """What a motion controller returns per tick.

    command: valve command per cylinder (normalised spool in [-1, 1] for mode "spool", flow in m³/s
    for mode "flow", actuator velocity in m/s for mode "velocity" (downstream compensators)); saturated: command hit its limit; parameter_estimates: shape
    (n_cylinders, len(parameter_names)); load_force_estimate [N] per cylinder (NaN if not estimated).
    """

    command: np.ndarray
    mode: str
    saturated: np.ndarray
    position_error: np.ndarray
    velocity_error: np.ndarray
    parameter_names: tuple[str, ...] = ()
    parameter_estimates: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    load_force_estimate: np.ndarray = field(default_factory=lambda: np.zeros(0))
