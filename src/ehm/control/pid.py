"""PID position controller with velocity feed-forward, output clamp and anti-windup — what a
ros2_control user would run today (a ``pid_controller`` on the position error plus a feed-forward on
the reference velocity). An extra baseline next to ARC/DRC.

    e = x_r − x,   u = K_ff(sgn ẋ_r)·ẋ_r + k_p·e + k_i·∫e dt + k_d·(ẋ_r − ẋ),   u ← clip(u, ±limit)

* The derivative acts on the measured velocity error (no numerical differentiation).
* K_ff is direction dependent (``feedforward_extend`` for ẋ_r ≥ 0, ``feedforward_retract`` otherwise):
  in ``spool`` mode it is the command per m/s of no-load velocity (e.g. A1/(kq1·√ΔP) on the supply
  edge); in ``flow`` mode it is the area (A1 or A2, m²) and the command is a flow in m³/s.
* Anti-windup by conditional integration (clamping): the integrator is not advanced on a tick whose
  unclipped output is saturated *and* whose error would drive it further into saturation.
* Mode: ``mode: spool`` (normalised spool command, proportional valve) or ``mode: flow``
  (pressure-compensated valve, m³/s); gains are in the units of the chosen command.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ehm.config import ConfigError, from_mapping
from ehm.control.base import (STATUS_OK, ControllerOutput, check_dt, neutral_output, read_measurement,
                              read_reference, require_names)


@dataclass(frozen=True)
class PidGains:
    """PID gains of one cylinder (units: [command] per the stated quantity).

    kp : per m.  ki : per (m·s).  kd : per (m/s).
    feedforward_extend, feedforward_retract : per (m/s) of reference velocity (≥ 0).
    command_limit : |command| limit (> 0): 1 for a spool, the section's flow limit [m³/s] for flow.
    """

    kp: float
    ki: float
    kd: float
    feedforward_extend: float
    feedforward_retract: float
    command_limit: float

    def validate(self):
        """Raise ValueError for negative gains or a non-positive limit."""
        for name in ("kp", "ki", "kd", "feedforward_extend", "feedforward_retract"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.command_limit > 0.0:
            raise ValueError(f"command_limit must be > 0, got {self.command_limit!r}")


@dataclass(frozen=True)
class PidParams:
    """PID section of ``config/control/pid.yaml``: mode and per-cylinder gains."""

    mode: Literal["spool", "flow"]
    cylinders: dict[str, PidGains]

    def validate(self):
        """Raise ValueError for no cylinders."""
        if not self.cylinders:
            raise ValueError("cylinders must name at least one cylinder")


class PidController:
    """PID + velocity feed-forward with clamp and conditional-integration anti-windup (kind ``"pid"``).

    Parameters
    ----------
    params : PidParams
    names : sequence of str (each must appear in ``params.cylinders``; ConfigError otherwise).
    """

    kind = "pid"
    parameter_names: tuple[str, ...] = ()
    #: the law reads positions and velocities only: a measurement without pressures (NaN) is complete
    reads_pressures = False

    def __init__(self, params: PidParams, names):
        self.names = require_names(names)
        self.params = params
        self.mode = params.mode
        missing = [n for n in self.names if n not in params.cylinders]
        if missing:
            raise ConfigError(f"cylinders.{missing[0]}", "no gains for this cylinder")
        self._g = [params.cylinders[n] for n in self.names]
        self.reset(None)

    @classmethod
    def from_mapping(cls, mapping, names):
        """Build from a config mapping (ConfigError naming the key if wrong)."""
        return cls(from_mapping(PidParams, mapping), names)

    @property
    def integral(self) -> np.ndarray:
        """Integrated position error ∫e dt per cylinder [m·s]."""
        return np.array(self._int)

    def reset(self, meas=None) -> None:
        """Zero the integrators (``meas`` accepted for interface symmetry, unused)."""
        self._int = [0.0] * len(self.names)

    def update(self, ref, meas, dt) -> ControllerOutput:
        """One tick: clipped command per cylinder. Never raises for bad inputs (neutral 0, ok=False)."""
        n = len(self.names)
        try:
            dt = check_dt(dt)
            xr, vr, _ = read_reference(ref, n)
            x, v = read_measurement(meas, n, pressures=self.reads_pressures)
        except ValueError as exc:
            return neutral_output(n, self.mode, str(exc))
        cmd, sat, e_out, ev_out = [0.0] * n, [False] * n, [0.0] * n, [0.0] * n
        for i, g in enumerate(self._g):
            e = xr[i] - x[i]
            ff = g.feedforward_extend if vr[i] >= 0.0 else g.feedforward_retract
            base = ff * vr[i] + g.kp * e + g.kd * (vr[i] - v[i])
            integ = self._int[i] + e * dt
            u = base + g.ki * integ
            lim = g.command_limit
            if u > lim or u < -lim:
                sat[i] = True
                if e * u > 0.0:           # error pushes further into saturation: hold the integrator
                    integ = self._int[i]
                    u = base + g.ki * integ
                u = min(max(u, -lim), lim)
            self._int[i] = integ
            cmd[i], e_out[i], ev_out[i] = u, -e, v[i] - vr[i]
        return ControllerOutput(command=np.array(cmd), mode=self.mode, saturated=np.array(sat),
                                position_error=np.array(e_out), velocity_error=np.array(ev_out),
                                parameter_names=(), parameter_estimates=np.zeros((n, 0)),
                                load_force_estimate=np.full(n, np.nan), ok=True, status=STATUS_OK)
