"""The CAN mapping of a machine: the ``can:`` section of its machine file (no ROS import).

Everything that ties the controller's signals to the bus lives here and in the DBC file it names; nothing
of it is in code. Layout (units SI unless a key says otherwise; see config/machine/single_cylinder.yaml)::

    can:
      dbc: config/machine/can/single_cylinder_rig.dbc   # frames, signals, raw scaling, cycle times
      command_mode: spool            # the ValveCommand mode the machine takes: spool | flow
      bus: {interface: socketcan, channel: can0, bitrate: 1000000, max_load: 0.6}
      heartbeat: Bridge_Heartbeat    # DBC message the bridge sends, the ECU watches
      status: ECU_Status             # DBC message the ECU sends
      sections:                      # one per valve section, in any order
        - {name: cylinder, message: Valve_Cylinder, sign: 1, command_deadband: 0.002,
           current_min: 300.0, current_max: 1200.0, ramp_up: 2.0e+5, ramp_down: 2.0e+5}
      cylinders:                     # sensors of each cylinder: SI value = scale * DBC value + offset
        - name: cylinder
          position: {message: Position_Cylinder, signal: Position, scale: 1.0e-3, offset: -0.025,
                     range: [-0.005, 0.505]}
          velocity: {...}
          head_pressure: {...}
          rod_pressure: {...}
      supply_pressure: {...}         # or null (not measured)
      load_sensing_pressure: null
      tank_pressure: 0.0             # Pa, not measured: the value reported in every sample
      timeouts: {command: 0.05, sensor: 0.02, ecu_status: 0.04, heartbeat: 0.04, reconnect: 0.5}
      safety: {...}                  # SafetyParams
      ecu: {valve_truth: {}}         # simulated ECU only: the valves' true characteristic (patches)

Which file holds the ``can:`` section: the one that describes the valve block — ``plant.hydraulics``
for the working arm, ``plant.machine`` for the single-cylinder rig (:func:`can_section_path`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Optional

from ehm.config import ConfigError, from_mapping, load_yaml


@dataclass(frozen=True)
class BusParams:
    """python-can bus: ``interface`` (socketcan on a machine; virtual or ehm_loopback in tests),
    ``channel`` (e.g. can0), ``bitrate`` [bit/s] (used for the bus-load budget and by interfaces that set
    it), ``max_load``: the worst-case bus load of the DBC's cyclic frames must stay below this fraction
    (0, 1]; ``receive_own_messages``: python-can option (false on a machine)."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000
    max_load: float = 0.6
    receive_own_messages: bool = False

    def validate(self) -> None:
        if not self.interface:
            raise ValueError("interface must be a python-can interface name")
        if not self.bitrate > 0:
            raise ValueError(f"bitrate must be > 0 bit/s, got {self.bitrate}")
        if not 0 < self.max_load <= 1:
            raise ValueError(f"max_load must be in (0, 1], got {self.max_load}")


@dataclass(frozen=True)
class SectionMap:
    """One valve section: the controller's command of cylinder ``name`` -> its DBC spool frame.

    sign: +1 if a positive command (extend) energises solenoid A, −1 if solenoid B.
    command_deadband: |normalised command| below this is neutral [-] (keeps noise around zero from
    toggling between the solenoids). current_min: solenoid current at which the spool starts to meter
    [mA] — the deadband compensation: any command outside the deadband starts from here.
    current_max: current at full opening [mA]. ramp_up / ramp_down: most rate of rise / fall of the
    metering current above current_min [mA/s] (neutral by the safety logic is immediate, never ramped).
    flow_extend / flow_retract: flow at full opening [m³/s] extending / retracting — needed for
    command_mode "flow" (the valve's calibration: commanded flow / this = normalised opening).
    """

    name: str
    message: str
    current_min: float
    current_max: float
    ramp_up: float
    ramp_down: float
    sign: int = 1
    command_deadband: float = 0.0
    flow_extend: Optional[float] = None
    flow_retract: Optional[float] = None

    def validate(self) -> None:
        if self.sign not in (1, -1):
            raise ValueError(f"sign must be 1 or -1, got {self.sign}")
        if not 0 <= self.command_deadband < 1:
            raise ValueError(f"command_deadband must be in [0, 1), got {self.command_deadband}")
        if not 0 <= self.current_min < self.current_max:
            raise ValueError(f"need 0 <= current_min < current_max [mA], got {self.current_min}, {self.current_max}")
        if not (self.ramp_up > 0 and self.ramp_down > 0):
            raise ValueError(f"ramp_up and ramp_down must be > 0 mA/s, got {self.ramp_up}, {self.ramp_down}")
        for f in ("flow_extend", "flow_retract"):
            v = getattr(self, f)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{f} must be > 0 m³/s, got {v}")

    @property
    def span(self) -> float:
        """Metering current span current_max − current_min [mA]."""
        return self.current_max - self.current_min


@dataclass(frozen=True)
class SensorMap:
    """One sensor signal: SI value = ``scale`` · (DBC physical value) + ``offset``; a value outside
    ``range`` = (min, max) [SI] is implausible."""

    message: str
    signal: str
    range: tuple[float, float]
    scale: float = 1.0
    offset: float = 0.0

    def validate(self) -> None:
        if self.scale == 0:
            raise ValueError("scale must not be 0")
        if not self.range[0] < self.range[1]:
            raise ValueError(f"range must be (min, max) with min < max, got {self.range}")

    def to_si(self, value: float) -> float:
        return self.scale * value + self.offset

    def from_si(self, value: float) -> float:
        return (value - self.offset) / self.scale

    def plausible(self, si_value: float) -> bool:
        return self.range[0] <= si_value <= self.range[1]


@dataclass(frozen=True)
class CylinderSensors:
    """The sensors of cylinder ``name``: position x [m] (rod extension from fully retracted), velocity
    ẋ [m/s] (measured by the position sensor), head and rod chamber pressure [Pa]."""

    name: str
    position: SensorMap
    velocity: SensorMap
    head_pressure: SensorMap
    rod_pressure: SensorMap

    def maps(self) -> dict[str, SensorMap]:
        return {"position": self.position, "velocity": self.velocity, "head_pressure": self.head_pressure,
                "rod_pressure": self.rod_pressure}


@dataclass(frozen=True)
class Timeouts:
    """[s] command: no valid valve command for this long -> neutral frames. sensor: a sensor frame older
    than this is late. ecu_status: the ECU status frame older than this -> fault. heartbeat: the ECU puts
    the valves neutral when the bridge heartbeat is older than this. reconnect: interval between attempts
    to reopen a failed bus."""

    command: float = 0.05
    sensor: float = 0.02
    ecu_status: float = 0.04
    heartbeat: float = 0.04
    reconnect: float = 0.5

    def validate(self) -> None:
        for f in ("command", "sensor", "ecu_status", "heartbeat", "reconnect"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"timeouts.{f} must be > 0 s, got {v}")
        for f in ("sensor", "ecu_status", "heartbeat"):
            if getattr(self, f) > self.command:
                raise ValueError(f"timeouts.{f} ({getattr(self, f)} s) must not exceed timeouts.command "
                                 f"({self.command} s): every fault must end in neutral valves within one "
                                 "command timeout")


@dataclass(frozen=True)
class SafetyParams:
    """The bridge's safety logic (ehm.hardware.safety).

    enable_delay [s]: every enable condition must hold this long before the valves are enabled.
    max_lost_frames: most consecutive frames that may be missing between two accepted ones (counter
    steps up to 1 + this are tolerated and counted; larger steps, repeats and checksum errors are faults).
    stuck_time [s]: a position sensor is stuck when its raw value has not changed for this long while
    motion is expected — the section's output opening is at least ``stuck_opening`` [-] and the cylinder
    is not within ``end_margin`` [m] of the end stop it is driven into, or the measured velocity is at
    least ``stuck_velocity`` [m/s]. latch_faults: a fault stays until :meth:`reset` (true) or clears after
    ``recovery_time`` [s] without fault (false). error_passive: what an error-passive controller does to
    the valves: neutral (fault) or warn (diagnostic only).
    """

    enable_delay: float = 0.05
    max_lost_frames: int = 2
    stuck_time: float = 0.1
    stuck_opening: float = 0.05
    stuck_velocity: float = 0.01
    end_margin: float = 0.002
    latch_faults: bool = True
    recovery_time: float = 0.2
    error_passive: Literal["neutral", "warn"] = "neutral"

    def validate(self) -> None:
        if not 0 <= self.max_lost_frames <= 14:
            raise ValueError(f"max_lost_frames must be in [0, 14], got {self.max_lost_frames}")
        for f in ("enable_delay", "recovery_time", "end_margin"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"{f} must be >= 0, got {getattr(self, f)}")
        for f in ("stuck_time", "stuck_opening", "stuck_velocity"):
            if not getattr(self, f) > 0:
                raise ValueError(f"{f} must be > 0, got {getattr(self, f)}")


@dataclass(frozen=True)
class EcuParams:
    """The simulated ECU (ehm.hardware.ecu): ``valve_truth`` maps a section name to patches of its
    SectionMap keys (current_min, current_max, sign) — the valve's true electrical characteristic when it
    differs from the bridge's calibration (default: the calibration is exact)."""

    valve_truth: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class CanConfig:
    """The ``can:`` section of a machine file (see the module docstring)."""

    dbc: str
    command_mode: Literal["spool", "flow"]
    heartbeat: str
    status: str
    sections: tuple[SectionMap, ...]
    cylinders: tuple[CylinderSensors, ...]
    bus: BusParams = field(default_factory=BusParams)
    supply_pressure: Optional[SensorMap] = None
    load_sensing_pressure: Optional[SensorMap] = None
    tank_pressure: float = 0.0
    timeouts: Timeouts = field(default_factory=Timeouts)
    safety: SafetyParams = field(default_factory=SafetyParams)
    ecu: EcuParams = field(default_factory=EcuParams)

    def validate(self) -> None:
        names = [s.name for s in self.sections]
        if not names:
            raise ValueError("at least one valve section is required")
        if len(set(names)) != len(names):
            raise ValueError(f"section names must be unique, got {names}")
        cyl = [c.name for c in self.cylinders]
        if sorted(cyl) != sorted(names):
            raise ValueError(f"cylinders {cyl} must be the valve sections {names}")
        if self.command_mode == "flow":
            for s in self.sections:
                if s.flow_extend is None or s.flow_retract is None:
                    raise ValueError(f"section {s.name}: command_mode flow needs flow_extend and flow_retract")
        for name, patch in self.ecu.valve_truth.items():
            if name not in names:
                raise ValueError(f"ecu.valve_truth: unknown section {name!r}")
            bad = set(patch) - {"current_min", "current_max", "sign"}
            if bad:
                raise ValueError(f"ecu.valve_truth.{name}: only current_min, current_max, sign may be patched, "
                                 f"got {sorted(bad)}")

    @property
    def names(self) -> tuple[str, ...]:
        """Cylinder names in section order (the order of every array the codec returns)."""
        return tuple(s.name for s in self.sections)

    def section(self, name: str) -> SectionMap:
        for s in self.sections:
            if s.name == name:
                return s
        raise KeyError(name)

    def cylinder(self, name: str) -> CylinderSensors:
        for c in self.cylinders:
            if c.name == name:
                return c
        raise KeyError(name)

    def dbc_path(self) -> Path:
        from ehm.sim.scenario import resolve_path

        return resolve_path(self.dbc)


def can_config_from_mapping(data: Mapping[str, Any], prefix: str = "can") -> CanConfig:
    """Validate a ``can:`` mapping (ConfigError naming the key)."""
    return from_mapping(CanConfig, data, prefix)


def load_can_config(path: str | Path) -> CanConfig:
    """The ``can:`` section of a machine file."""
    data = load_yaml(path)
    if "can" not in data:
        raise ConfigError("can", f"missing section in {path}")
    return can_config_from_mapping(data["can"])


def can_section_path(plant_cfg) -> Path:
    """The machine file holding the ``can:`` section of a scenario's plant: ``plant.hydraulics`` for the
    arm (the valve block's file), ``plant.machine`` for the rig."""
    from ehm.sim.scenario import resolve_path

    return resolve_path(plant_cfg.hydraulics if plant_cfg.kind == "arm" else plant_cfg.machine)


def load_scenario_can_config(plant_cfg, overrides: Mapping[str, Any] | None = None) -> CanConfig:
    """The CAN mapping of a scenario's plant, with ``overrides`` deep-merged onto the ``can:`` mapping."""
    from ehm.sim.scenario import deep_merge

    path = can_section_path(plant_cfg)
    data = load_yaml(path)
    if "can" not in data:
        raise ConfigError("can", f"missing section in {path}")
    return can_config_from_mapping(deep_merge(data["can"], overrides or {}))


def cylinder_geometries(plant_cfg, names) -> tuple:
    """CylinderGeometry of the scenario plant's cylinders named ``names`` (bore, rod, stroke), read from
    the machine file without building the plant: the rig's ``plant.geometry`` (with the scenario's
    overrides), the arm's ``cylinders`` table."""
    from ehm.kinematics.geometry import CylinderGeometry
    from ehm.sim.scenario import deep_merge, resolve_path

    data = load_yaml(resolve_path(plant_cfg.machine))
    if plant_cfg.kind == "cylinder":
        plant = deep_merge(data.get("plant", data), plant_cfg.overrides)
        geo = from_mapping(CylinderGeometry, plant["geometry"], "plant.geometry")
        table = {"cylinder": geo}
    else:
        table = {k: from_mapping(CylinderGeometry, v, f"cylinders.{k}") for k, v in data["cylinders"].items()}
    missing = [n for n in names if n not in table]
    if missing:
        raise ConfigError("can.sections", f"cylinders {missing} are not in {plant_cfg.machine}")
    return tuple(table[n] for n in names)
