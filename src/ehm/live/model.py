"""What the live view derives from the graph's topics, without ROS: the tracking panel's values and the
arm's state for the 3D scene.

:class:`LiveModel` is fed the decoded content of the ehm topics (plain numbers) and gives, on request,

- :meth:`LiveModel.tracking` — one message of the ``/ehm/live/tracking`` channel (JSON): per cylinder the
  rod position x and the planned x_p [mm] and the tracking error x − x_p [mm] (x_p at the state's time,
  continued from the newest planner sample k not newer than the state, with its velocity and acceleration:
  x_p(t) = x_p,k + ẋ_p,k·Δt + ½·ẍ_p,k·Δt², Δt = t − t_k ≥ 0; ``planned_age_ms`` = Δt),
  the controller's error x − x_r [mm], valve commands and saturation, head/rod pressures [bar], pump flow
  [L/min], load-sensing and supply pressure [bar], and for the arm the tipping state and its margin [m];
- :attr:`LiveModel.positions`, :attr:`LiveModel.tipping_moment`, :attr:`LiveModel.desired_tool` — the
  scene's inputs.

Units on the channel are the display units their names carry (``_mm``, ``_bar``, ``_l_per_min``); the
model's inputs are SI. A value that is not finite (NaN by design, e.g. the error of a controller without
reference) goes out as null: the channel is strict JSON.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

#: Derived channels of the live view (ehm.live.bridge advertises them).
TRACKING_TOPIC = "/ehm/live/tracking"
SCENE_TOPIC = "/ehm/live/scene"
TF_TOPIC = "/ehm/live/tf"

#: Planner samples kept to pair a state with the newest sample not newer than it.
PLANNED_HISTORY = 16

#: Display-unit conversions of the tracking channel.
M_TO_MM = 1e3
PA_TO_BAR = 1e-5
M3S_TO_L_PER_MIN = 6e4


def _ns_stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}


def _finite_or_none(v: float) -> Optional[float]:
    return float(v) if math.isfinite(v) else None


def _finite_list(values, scale: float = 1.0) -> list:
    return [_finite_or_none(scale * v) for v in values]


@dataclass
class LiveModel:
    """Latest values of the graph's topics (SI units, stamps in ns)."""

    names: tuple[str, ...] = ()
    state_ns: Optional[int] = None
    positions: Optional[tuple[float, ...]] = None
    velocities: Optional[tuple[float, ...]] = None
    planned_history: collections.deque = field(default_factory=lambda: collections.deque(maxlen=PLANNED_HISTORY))
    command: Optional[tuple[float, ...]] = None
    controller: Optional[dict] = None
    hydraulics: Optional[dict] = None
    desired_tool: Optional[tuple[float, float]] = None
    tipping: Optional[object] = None
    extra: dict = field(default_factory=dict)

    def on_state(self, t_ns: int, names: Sequence[str], position: Sequence[float],
                 velocity: Sequence[float] = ()) -> None:
        """/ehm/cylinder_states: rod extensions x [m], ẋ [m/s]."""
        self.names = tuple(names)
        self.state_ns = int(t_ns)
        self.positions = tuple(float(v) for v in position)
        self.velocities = tuple(float(v) for v in velocity)

    def on_planned(self, t_ns: int, names: Sequence[str], position, velocity, acceleration) -> None:
        """/ehm/planned: x_p [m], ẋ_p [m/s], ẍ_p [m/s²] of planner sample t_k (samples in stamp order)."""
        if not self.names:
            self.names = tuple(names)
        h = self.planned_history
        if h and int(t_ns) < h[-1][0]:
            h.clear()   # time went back: a new run
        h.append((int(t_ns), tuple(float(v) for v in position), tuple(float(v) for v in velocity),
                  tuple(float(v) for v in acceleration)))

    def on_controller(self, position_error, command, saturated) -> None:
        """/ehm/controller_state: x − x_r [m], valve commands, saturation flags."""
        self.controller = {"position_error": tuple(float(v) for v in position_error),
                           "command": tuple(float(v) for v in command),
                           "saturated": tuple(bool(v) for v in saturated)}

    def on_command(self, command) -> None:
        """/ehm/valve_commands: the commands sent to the valves."""
        self.command = tuple(float(v) for v in command)

    def on_hydraulics(self, head_pressure, rod_pressure, supply_pressure: float, pump_flow: float,
                      load_sensing_pressure: float, tipping_moment: float) -> None:
        """/ehm/hydraulics: pressures [Pa], pump flow [m³/s], tipping moment [N m]."""
        self.hydraulics = {"head": tuple(float(v) for v in head_pressure), "rod": tuple(float(v) for v in rod_pressure),
                           "supply": float(supply_pressure), "pump_flow": float(pump_flow),
                           "load_sensing": float(load_sensing_pressure), "tipping_moment": float(tipping_moment)}

    def on_desired_tool(self, x: float, z: float) -> None:
        """/ehm/end_effector/desired: tool position (x, z) [m]."""
        self.desired_tool = (float(x), float(z))

    @property
    def tipping_moment(self) -> Optional[float]:
        return None if self.hydraulics is None else self.hydraulics["tipping_moment"]

    def planned_sample(self, t_ns: int):
        """(t_k [ns], x_p, ẋ_p, ẍ_p) of the newest planner sample not newer than t_ns (None if none is)."""
        for sample in reversed(self.planned_history):
            if sample[0] <= int(t_ns):
                return sample
        return None

    def planned_at(self, t_ns: int) -> Optional[tuple[float, ...]]:
        """x_p [m] at t_ns, continued from :meth:`planned_sample` (None without one)."""
        s = self.planned_sample(t_ns)
        if s is None:
            return None
        tk, x, v, a = s
        dt = (int(t_ns) - tk) * 1e-9
        return tuple(xi + vi * dt + 0.5 * ai * dt * dt for xi, vi, ai in zip(x, v, a))

    def tracking(self) -> Optional[dict]:
        """The ``/ehm/live/tracking`` message of the latest state (None before the first state)."""
        if self.positions is None or self.state_ns is None:
            return None
        n = len(self.positions)
        out: dict = {"timestamp": _ns_stamp(self.state_ns), "time": self.state_ns * 1e-9, "name": list(self.names),
                     "position_mm": _finite_list(self.positions, M_TO_MM)}
        sample = self.planned_sample(self.state_ns)
        xp = self.planned_at(self.state_ns)
        if xp is not None and len(xp) == n:
            out["planned_age_ms"] = (self.state_ns - sample[0]) * 1e-6
            out["planned_mm"] = _finite_list(xp, M_TO_MM)
            out["error_mm"] = _finite_list([x - p for x, p in zip(self.positions, xp)], M_TO_MM)
        if self.controller is not None:
            out["controller_error_mm"] = _finite_list(self.controller["position_error"], M_TO_MM)
            out["saturated"] = list(self.controller["saturated"])
        cmd = self.command if self.command is not None else (self.controller or {}).get("command")
        if cmd is not None:
            out["command"] = _finite_list(cmd)
        h = self.hydraulics
        if h is not None:
            out["head_pressure_bar"] = _finite_list(h["head"], PA_TO_BAR)
            out["rod_pressure_bar"] = _finite_list(h["rod"], PA_TO_BAR)
            out["supply_pressure_bar"] = _finite_or_none(PA_TO_BAR * h["supply"])
            out["load_sensing_pressure_bar"] = _finite_or_none(PA_TO_BAR * h["load_sensing"])
            out["pump_flow_l_per_min"] = _finite_or_none(M3S_TO_L_PER_MIN * h["pump_flow"])
        if self.tipping is not None:
            out["tipping_state"] = self.tipping.state
            out["tipping_margin_m"] = _finite_or_none(self.tipping.margin)
        return out


#: JSON schema of the ``/ehm/live/tracking`` channel.
TRACKING_SCHEMA = {
    "title": "ehm.live.Tracking",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "time": {"type": "number", "description": "state stamp [s]"},
        "planned_age_ms": {"type": "number", "description": "state stamp - planner sample stamp [ms]"},
        "name": {"type": "array", "items": {"type": "string"}},
        "position_mm": {"type": "array", "items": {"type": ["number", "null"]}, "description": "rod extension x [mm]"},
        "planned_mm": {"type": "array", "items": {"type": ["number", "null"]}, "description": "planned x_p [mm]"},
        "error_mm": {"type": "array", "items": {"type": ["number", "null"]}, "description": "x - x_p [mm]"},
        "controller_error_mm": {"type": "array", "items": {"type": ["number", "null"]}, "description": "x - x_r [mm]"},
        "command": {"type": "array", "items": {"type": ["number", "null"]}, "description": "valve commands"},
        "saturated": {"type": "array", "items": {"type": "boolean"}},
        "head_pressure_bar": {"type": "array", "items": {"type": ["number", "null"]}},
        "rod_pressure_bar": {"type": "array", "items": {"type": ["number", "null"]}},
        "supply_pressure_bar": {"type": ["number", "null"]},
        "load_sensing_pressure_bar": {"type": ["number", "null"]},
        "pump_flow_l_per_min": {"type": ["number", "null"]},
        "tipping_state": {"type": "string", "enum": ["stable", "warning", "tipping"]},
        "tipping_margin_m": {"type": "number", "description": "centre of mass behind the front axle [m]"},
    },
}
