"""Flow-mode controllers for pressure-compensated valves: the lightweight controller (seed §4.2) and
the open-loop feed-forward baseline C3.

With an upstream pressure compensator the valve command *is* a flow (m³/s), independent of load, so
the motion loop only needs a velocity law and an area:

    lightweight (seed 4.15–4.16):  v = ẋ_r + k_p·(x_r − x) + k_v·(ẋ_r − ẋ),   Q = v·A
    open loop C3:                  Q = ẋ_r·A

A = head area A1 when ẋ_r ≥ 0 (extending, flow into the head side) and rod area A2 otherwise (the
task's convention: the area follows the *reference* direction, also when a feedback correction has
the opposite sign). Q is clipped to ±flow_limit; ``saturated`` reports it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehm.config import ConfigError, from_mapping
from ehm.control.base import (STATUS_OK, ControllerOutput, check_dt, neutral_output, read_measurement,
                              read_reference, require_names)


@dataclass(frozen=True)
class FlowCylinderModel:
    """Areas and flow limit of one cylinder.

    head_area, rod_area : piston areas A1, A2 [m²] (> 0).
    flow_limit : largest |Q| the valve section can deliver [m³/s] (> 0).
    """

    head_area: float
    rod_area: float
    flow_limit: float

    def validate(self):
        """Raise ValueError for non-positive values."""
        for name in ("head_area", "rod_area", "flow_limit"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class LightweightParams:
    """Lightweight controller gains (``config/control/lightweight.yaml``).

    kp : position gain k_p [1/s] (≥ 0). kv : velocity gain k_v [-] (≥ 0).
    cylinders : dict name -> FlowCylinderModel.
    """

    kp: float
    kv: float
    cylinders: dict[str, FlowCylinderModel]

    def validate(self):
        """Raise ValueError for negative gains or no cylinders."""
        if self.kp < 0.0 or self.kv < 0.0:
            raise ValueError(f"kp, kv must be >= 0, got {self.kp}, {self.kv}")
        if not self.cylinders:
            raise ValueError("cylinders must name at least one cylinder")


@dataclass(frozen=True)
class OpenLoopParams:
    """Open-loop feed-forward C3 (``config/control/open_loop.yaml``): cylinders only."""

    cylinders: dict[str, FlowCylinderModel]

    def validate(self):
        """Raise ValueError for no cylinders."""
        if not self.cylinders:
            raise ValueError("cylinders must name at least one cylinder")


class _FlowController:
    mode = "flow"
    parameter_names: tuple[str, ...] = ()
    #: the law reads positions and velocities only: a measurement without pressures (NaN) is complete
    reads_pressures = False

    def __init__(self, params, names, kp: float, kv: float):
        self.names = require_names(names)
        self.params = params
        missing = [n for n in self.names if n not in params.cylinders]
        if missing:
            raise ConfigError(f"cylinders.{missing[0]}", "no model for this cylinder")
        ms = [params.cylinders[n] for n in self.names]
        self._a1 = [m.head_area for m in ms]
        self._a2 = [m.rod_area for m in ms]
        self._qmax = [m.flow_limit for m in ms]
        self._kp, self._kv = kp, kv

    def reset(self, meas=None) -> None:
        """No internal state; accepted for interface symmetry."""

    def update(self, ref, meas, dt) -> ControllerOutput:
        """Flow command per cylinder [m³/s] for reference ``ref`` and measurement ``meas``.

        Never raises for bad inputs: NaN/inf/missing/wrong-length data or dt ≤ 0 give Q = 0,
        ``ok=False`` and a ``status`` text. The open-loop controller still needs a valid
        measurement (it reports the tracking error).
        """
        n = len(self.names)
        try:
            check_dt(dt)
            xr, vr, _ = read_reference(ref, n)
            x, v = read_measurement(meas, n, pressures=self.reads_pressures)
        except ValueError as exc:
            return neutral_output(n, self.mode, str(exc))
        kp, kv = self._kp, self._kv
        cmd, sat, e, ev = [0.0] * n, [False] * n, [0.0] * n, [0.0] * n
        for i in range(n):
            vin = vr[i] + kp * (xr[i] - x[i]) + kv * (vr[i] - v[i])
            q = vin * (self._a1[i] if vr[i] >= 0.0 else self._a2[i])
            qm = self._qmax[i]
            if q > qm or q < -qm:
                q, sat[i] = (qm if q > 0 else -qm), True
            cmd[i], e[i], ev[i] = q, x[i] - xr[i], v[i] - vr[i]
        return ControllerOutput(command=np.array(cmd), mode=self.mode, saturated=np.array(sat),
                                position_error=np.array(e), velocity_error=np.array(ev),
                                parameter_names=(), parameter_estimates=np.zeros((n, 0)),
                                load_force_estimate=np.full(n, np.nan), ok=True, status=STATUS_OK)


class LightweightController(_FlowController):
    """Seed §4.2 lightweight PD + velocity feed-forward controller (mode ``"flow"``, kind ``"lightweight"``).

    Parameters
    ----------
    params : LightweightParams
    names : sequence of str (each must appear in ``params.cylinders``; ConfigError otherwise).
    """

    kind = "lightweight"

    def __init__(self, params: LightweightParams, names):
        super().__init__(params, names, params.kp, params.kv)

    @classmethod
    def from_mapping(cls, mapping, names):
        """Build from a config mapping (ConfigError naming the key if wrong)."""
        return cls(from_mapping(LightweightParams, mapping), names)


class OpenLoopFeedforward(_FlowController):
    """C3: Q = ẋ_r·A, no feedback (mode ``"flow"``, kind ``"open_loop"``).

    Parameters
    ----------
    params : OpenLoopParams
    names : sequence of str (each must appear in ``params.cylinders``; ConfigError otherwise).
    """

    kind = "open_loop"

    def __init__(self, params: OpenLoopParams, names):
        super().__init__(params, names, 0.0, 0.0)

    @classmethod
    def from_mapping(cls, mapping, names):
        """Build from a config mapping (ConfigError naming the key if wrong)."""
        return cls(from_mapping(OpenLoopParams, mapping), names)
