"""The four layers as tick-driven objects around the cores (no ROS import).

Each node of the ROS graph owns exactly one of these and calls the same methods, on the same ticks, with
the same values as the offline loop (:mod:`ehm.sim.loop`): that is what makes the graph and the offline
loop give identical results. Time of control tick k is :func:`tick_time` (k, period_ns).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehm.signals import CylinderMeasurement, PlannedSample, Reference

NS_PER_S = 1_000_000_000


def tick_time(k: int, period_ns: int) -> float:
    """Time [s] of control tick ``k`` — the one formula used by the nodes and the offline loop."""
    return (k * period_ns) / NS_PER_S


def period_ns_of(rate_hz: float) -> int:
    p = NS_PER_S / float(rate_hz)
    if rate_hz <= 0 or abs(p - round(p)) > 1e-6:
        raise ValueError(f"rate {rate_hz} Hz must be > 0 and give an integer period in ns")
    return int(round(p))


class CommandLayer:
    """Command layer: a setpoint source sampled at the command ticks."""

    def __init__(self, source, kinematics=None):
        self.source = source
        self.kinematics = kinematics
        self.names = tuple(source.names)

    def reset(self, meas: CylinderMeasurement) -> None:
        self.source.reset(meas.position)

    def tick(self, t: float):
        """The Setpoint for command tick at time ``t`` [s]."""
        return self.source.sample(t)

    def measured_pose(self, meas: CylinderMeasurement):
        """Tool pose by FK of the measured cylinder positions (None for the rig)."""
        if self.kinematics is None:
            return None
        return self.kinematics.forward(meas.position)


class PlanningLayer:
    """Trajectory-planning layer: holds the latest setpoint and steps the planner at the planner ticks.

    Between command ticks the reference is the last setpoint held (``zoh``: x_d constant, ẋ_d = 0) or
    extrapolated with its velocity (``foh``: x_d + ẋ_d·(t − t_sp), ẋ_d). The published sample of planner
    tick i is the planned state *at* tick i with the acceleration held over [t_i, t_i + T): exactly the
    zero-order-hold trajectory of the planner (eq. 3.2), which the controller propagates in between.
    """

    def __init__(self, planner, names, hold: str = "foh"):
        if hold not in ("foh", "zoh"):
            raise ValueError(f"reference_hold must be 'foh' or 'zoh', got {hold!r}")
        self.planner = planner
        self.names = tuple(names)
        self.hold = hold
        self._sp_t = None
        self._sp_x = None
        self._sp_v = None

    def reset(self, meas: CylinderMeasurement) -> None:
        self.planner.reset(meas.position, meas.velocity)
        self._sp_t = None

    def set_setpoint(self, t: float, setpoint) -> None:
        self._sp_t = float(t)
        self._sp_x = np.asarray(setpoint.position, dtype=float)
        self._sp_v = np.asarray(setpoint.velocity, dtype=float)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self._sp_t is None:
            return self.planner.position, np.zeros(len(self.names))
        if self.hold == "zoh":
            return self._sp_x, np.zeros(len(self.names))
        return self._sp_x + self._sp_v * (t - self._sp_t), self._sp_v

    def tick(self, t: float) -> PlannedSample:
        x_i, v_i = self.planner.position, self.planner.velocity
        xd, vd = self.reference(t)
        nxt = self.planner.step(xd, vd)
        return PlannedSample(x_i, v_i, nxt.acceleration, nxt.velocity_min, nxt.velocity_max,
                             nxt.acceleration_min, nxt.acceleration_max)


class ControlLayer:
    """Motion-control layer: propagates the latest planned sample and runs the controller every tick."""

    def __init__(self, controller, names):
        from ehm.control.reference import ReferencePropagator

        self.controller = controller
        self.names = tuple(names)
        self.propagator = ReferencePropagator(self.names)

    def reset(self, meas: CylinderMeasurement) -> None:
        self.controller.reset(meas)

    def set_plan(self, t: float, sample: PlannedSample) -> None:
        self.propagator.set_sample(sample, t)

    def tick(self, t: float, meas: CylinderMeasurement, dt: float):
        """(Reference, ControlOutput) at control tick time ``t`` [s]."""
        ref: Reference = self.propagator.reference(t)
        return ref, self.controller.update(ref, meas, dt)


@dataclass
class TickSchedule:
    """Which layers act on control tick k (integer ratios of the rates)."""

    planner_every: int
    command_every: int

    def is_command_tick(self, k: int) -> bool:
        return k % self.command_every == 0

    def is_planner_tick(self, k: int) -> bool:
        return k % self.planner_every == 0
