"""Flow-mode controllers for pressure-compensated valves: the lightweight controller (seed §4.2) and
the open-loop feed-forward baseline C3.

With an upstream pressure compensator the valve command *is* a flow (m³/s), independent of load, so
the motion loop only needs a velocity law and an area:

    lightweight (seed 4.15–4.16):  v = ẋ_r + k_p·(x_r − x) + k_v·(ẋ_r − ẋ_f) − g(x)·F̃_h,   Q = v·A
                                   (ẋ_f filtered velocity, F̃_h high-passed hydraulic force: damping of
                                   the arm's lightly damped hydraulic modes, see LightweightController)
    open loop C3:                  Q = ẋ_r·A

A = head area A1 when ẋ_r ≥ 0 (extending, flow into the head side) and rod area A2 otherwise (the
task's convention: the area follows the *reference* direction, also when a feedback correction has
the opposite sign). Q is clipped to ±flow_limit; ``saturated`` reports it.

With downstream compensators (seed §4.2: "the desired actuator velocity (for downstream compensation)")
the lightweight controller's ``compensation: downstream`` sends v itself (command mode ``"velocity"``,
m/s) to a section whose valve electronics turn it into a spool opening (the plant's downstream circuit,
:mod:`ehm.plant.load_sensing`); v is clipped to ±flow_limit/A with A of the direction of v.
"""

from __future__ import annotations

import math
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
class LightweightCylinderModel(FlowCylinderModel):
    """Data-sheet numbers of one cylinder for the lightweight controller's damping terms.

    head_area, rod_area [m²], flow_limit [m³/s] as :class:`FlowCylinderModel`; stroke L [m],
    dead_volume_head, dead_volume_rod [m³] (V1 = V01 + A1·x, V2 = V02 + A2·(L − x)) and effective_mass
    m_eff [kg] (the arm's inertia as this cylinder sees it, a nominal value over the workspace) set the
    pose-scheduled pressure-feedback gain; 0 for effective_mass switches that cylinder's feedback off.
    """

    stroke: float = 0.5
    dead_volume_head: float = 3.0e-4
    dead_volume_rod: float = 3.0e-4
    effective_mass: float = 0.0

    def validate(self):
        super().validate()
        for name in ("stroke", "dead_volume_head", "dead_volume_rod"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.effective_mass >= 0.0:
            raise ValueError(f"effective_mass must be >= 0, got {self.effective_mass!r}")


@dataclass(frozen=True)
class LightweightParams:
    """Lightweight controller gains (``config/control/lightweight.yaml``).

    kp : position gain k_p [1/s] (≥ 0). kv : velocity gain k_v [-] (≥ 0), on the filtered velocity.
    velocity_filter : time constant T_v of the first-order filter of the measured ẋ [s] (> 0).
    pressure_damping : damping ratio ζ_p [-] (≥ 0) the pressure feedback adds to the cylinder's hydraulic
    mode (0: no pressure feedback, the law then reads no pressures). pressure_filter : corner ω_f [rad/s] of
    the high-pass on the hydraulic force (> 0): static loads pass, the oscillation is fed back.
    bulk_modulus : data-sheet βe [Pa] of the stiffness k_h(x).
    cylinders : dict name -> LightweightCylinderModel.
    compensation : "upstream" (valve input Q = v·A [m³/s], command mode "flow", eq. 4.16) or "downstream"
    (valve input v [m/s], command mode "velocity", for downstream-compensated sections).
    """

    kp: float
    kv: float
    cylinders: dict[str, LightweightCylinderModel]
    velocity_filter: float = 0.01
    pressure_damping: float = 0.0
    pressure_filter: float = 5.0
    bulk_modulus: float = 7.0e8
    compensation: str = "upstream"

    def validate(self):
        """Raise ValueError for negative gains, no cylinders or an unknown compensation."""
        if self.compensation not in ("upstream", "downstream"):
            raise ValueError(f"compensation must be 'upstream' or 'downstream', got {self.compensation!r}")
        if self.kp < 0.0 or self.kv < 0.0:
            raise ValueError(f"kp, kv must be >= 0, got {self.kp}, {self.kv}")
        if not self.cylinders:
            raise ValueError("cylinders must name at least one cylinder")
        if not (self.velocity_filter > 0.0 and self.pressure_filter > 0.0 and self.bulk_modulus > 0.0):
            raise ValueError("velocity_filter, pressure_filter and bulk_modulus must be > 0")
        if not self.pressure_damping >= 0.0:
            raise ValueError(f"pressure_damping must be >= 0, got {self.pressure_damping}")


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


class LightweightController:
    """Seed §4.2 lightweight controller (kind ``"lightweight"``), eq. (4.15) with its damping terms::

        ẋ_f' = (ẋ − ẋ_f)/T_v                                   (filtered velocity)
        F_h = A1·P1 − A2·P2,  F_lp' = ω_f·(F_h − F_lp),  F̃ = F_h − F_lp      (high-passed load force)
        v   = ẋ_r + k_p·(x_r − x) + k_v·(ẋ_r − ẋ_f) − g(x)·F̃
        g(x) = 2ζ_p/√(k_h(x)·m_eff),  k_h(x) = βe·(A1²/V1(x) + A2²/V2(x))

    On a flow-fed cylinder (compensated meter-in) the hydraulic mode m_eff·ẍ = F_h, Ḟ_h = k_h·(v − ẋ) is
    nearly undamped; feeding back −g·F_h adds ζ = g·√(k_h·m_eff)/2 = ζ_p (closed form, tested). The gain is
    scheduled over the pose through the stroke position x (k_h(x) from the data-sheet volumes).
    Q = v·A (A1 if ẋ_r ≥ 0 else A2), clipped to ±flow_limit [m³/s] (``compensation: upstream``, mode
    ``"flow"``); or, for downstream-compensated sections (``compensation: downstream``, mode
    ``"velocity"``), the valve input is v [m/s] itself, clipped to ±flow_limit/A (A of v's direction).

    Parameters
    ----------
    params : LightweightParams
    names : sequence of str (each must appear in ``params.cylinders``; ConfigError otherwise).
    """

    kind = "lightweight"
    mode = "flow"
    parameter_names: tuple[str, ...] = ()
    #: the shipped configuration reads pressures (pressure feedback); see :meth:`reads_pressures_of`
    reads_pressures = True

    @staticmethod
    def reads_pressures_of(mapping) -> bool:
        """Whether a parameter mapping's law reads the chamber pressures: only with pressure feedback."""
        return float((mapping or {}).get("pressure_damping", 0.0)) > 0.0

    def __init__(self, params: LightweightParams, names):
        self.names = require_names(names)
        self.params = params
        missing = [n for n in self.names if n not in params.cylinders]
        if missing:
            raise ConfigError(f"cylinders.{missing[0]}", "no model for this cylinder")
        self._m = [params.cylinders[n] for n in self.names]
        #: reads the chamber pressures only when the pressure feedback is on
        self.reads_pressures = params.pressure_damping > 0.0
        #: valve input: "flow" [m³/s] (upstream compensators) or "velocity" [m/s] (downstream)
        self.mode = "velocity" if params.compensation == "downstream" else "flow"
        self.reset(None)

    @classmethod
    def from_mapping(cls, mapping, names):
        """Build from a config mapping (ConfigError naming the key if wrong)."""
        return cls(from_mapping(LightweightParams, mapping), names)

    def reset(self, meas=None) -> None:
        """Filters restart from ``meas`` (ẋ_f = ẋ, F_lp = F_h) or from zero without one."""
        n = len(self.names)
        self._vf = [0.0] * n
        self._flp = [None] * n
        if meas is not None:
            try:
                x, v = read_measurement(meas, n, pressures=False)
                self._vf = list(v)
            except ValueError:
                pass

    def pressure_gain(self, i: int, x: float) -> float:
        """g(x) of cylinder i at stroke position x [m] [(m/s)/N]."""
        p, m = self.params, self._m[i]
        if p.pressure_damping <= 0.0 or m.effective_mass <= 0.0:
            return 0.0
        xc = min(max(x, 0.0), m.stroke)
        V1 = m.dead_volume_head + m.head_area * xc
        V2 = m.dead_volume_rod + m.rod_area * (m.stroke - xc)
        kh = p.bulk_modulus * (m.head_area ** 2 / V1 + m.rod_area ** 2 / V2)
        return 2.0 * p.pressure_damping / math.sqrt(kh * m.effective_mass)

    def update(self, ref, meas, dt) -> ControllerOutput:
        """Valve command per cylinder: flow [m³/s] (mode "flow") or velocity [m/s] (mode "velocity").

        Never raises for bad inputs: NaN/inf/missing/wrong-length data or dt ≤ 0 give 0, ``ok=False`` and a
        ``status`` text; the filters are then left unchanged.
        """
        n = len(self.names)
        p = self.params
        try:
            dt = check_dt(dt)
            xr, vr, _ = read_reference(ref, n)
            meas_v = read_measurement(meas, n, pressures=self.reads_pressures)
        except ValueError as exc:
            return neutral_output(n, self.mode, str(exc))
        x, v = meas_v[0], meas_v[1]
        av = dt / (p.velocity_filter + dt)          # backward-Euler first-order filter
        af = p.pressure_filter * dt / (1.0 + p.pressure_filter * dt)
        down = self.mode == "velocity"
        cmd, sat, e, ev = [0.0] * n, [False] * n, [0.0] * n, [0.0] * n
        vf_new, flp_new = list(self._vf), list(self._flp)
        for i, m in enumerate(self._m):
            vf = self._vf[i] + av * (v[i] - self._vf[i])
            vin = vr[i] + p.kp * (xr[i] - x[i]) + p.kv * (vr[i] - vf)
            if self.reads_pressures:
                fh = m.head_area * meas_v[2][i] - m.rod_area * meas_v[3][i]
                flp = fh if self._flp[i] is None else self._flp[i] + af * (fh - self._flp[i])
                vin -= self.pressure_gain(i, x[i]) * (fh - flp)
                flp_new[i] = flp
            vf_new[i] = vf
            if down:
                vm = m.flow_limit / (m.head_area if vin > 0.0 else m.rod_area)
                q = vin
            else:
                area = m.head_area if vr[i] >= 0.0 else m.rod_area
                q, vm = vin * area, m.flow_limit
            if q > vm or q < -vm:
                q, sat[i] = (vm if q > 0 else -vm), True
            cmd[i], e[i], ev[i] = q, x[i] - xr[i], v[i] - vr[i]
        self._vf, self._flp = vf_new, flp_new
        return ControllerOutput(command=np.array(cmd), mode=self.mode, saturated=np.array(sat),
                                position_error=np.array(e), velocity_error=np.array(ev),
                                parameter_names=(), parameter_estimates=np.zeros((n, 0)),
                                load_force_estimate=np.full(n, np.nan), ok=True, status=STATUS_OK)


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
