"""DBC codec of the valve block and its sensors (cantools; no ROS import).

- :class:`FrameCodec`: a DBC database checked against the layout rules of :mod:`ehm.hardware.e2e`
  (byte 0 ``Crc``, bits 8..11 ``Counter``, a ``GenMsgCycleTime`` for every frame), and the frames of the
  mapping of :class:`ehm.hardware.config.CanConfig` present with their signals. ``encode`` sets the
  counter and the checksum; ``decode`` checks the checksum and returns the physical values (with the
  DBC's value-table choices, e.g. a sensor's ``Error`` code, as strings).
- :class:`ValveOutput`: one section's command -> solenoid current. The normalised opening
  u ∈ [−1, 1] (mode "spool": the command itself; mode "flow": Q / flow at full opening in the direction
  of Q) is mapped with the deadband compensation
  ``I = current_min + |u|·(current_max − current_min)`` for |u| ≥ command_deadband, else 0 (neutral),
  the solenoid chosen by sign(u)·sign. The metering part e = ±(I − current_min) [mA] is rate limited
  by ramp_up / ramp_down [mA/s] (a change of direction ramps down through neutral first); the jump over
  the deadband itself is not ramped (it produces no flow), and a safety neutral is immediate.
- :class:`SensorDecoder`: sensor frames -> the newest value of every sensor signal in SI units
  (``scale``·value + ``offset`` of the mapping), with its plausibility; :meth:`SensorDecoder.measurement`
  assembles a :class:`ehm.signals.CylinderMeasurement`. Positions, velocities and pressures are
  measured (the position sensor delivers the velocity); the head/rod flows are the displacement flows
  A_head·ẋ and A_rod·ẋ and the pump flow their meter-in sum — derived, since a machine has no flow meters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

import numpy as np

from ehm.config import ConfigError
from ehm.hardware import e2e
from ehm.hardware.config import CanConfig, SectionMap, SensorMap
from ehm.signals import CylinderMeasurement

#: Names of the protection signals every cyclic frame carries.
CRC_SIGNAL = "Crc"
COUNTER_SIGNAL = "Counter"
#: Value-table entries of the spool frames' Direction signal.
DIRECTION_NEUTRAL, DIRECTION_A, DIRECTION_B = "NEUTRAL", "A", "B"


def load_database(path):
    """The cantools database of a DBC file (ConfigError if it does not load)."""
    import cantools

    try:
        return cantools.database.load_file(str(path), strict=True)
    except FileNotFoundError as exc:
        raise ConfigError("can.dbc", f"DBC file not found: {path}") from exc
    except Exception as exc:  # cantools raises its own ParseError/Error types
        raise ConfigError("can.dbc", f"{path}: {exc}") from exc


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Worst-case length of a classic CAN data frame with ``dlc`` bytes, bit stuffing included [bit]
    (Davis et al. 2007: 8n + g + 13 + ⌊(g + 8n − 1)/4⌋ with g = 34 (11-bit id) or 54 (29-bit id)),
    plus the 3-bit interframe space."""
    g = 54 if extended else 34
    return 8 * dlc + g + 13 + (g + 8 * dlc - 1) // 4 + 3


@dataclass(frozen=True)
class FrameSpec:
    """One DBC frame: name, id, DLC [byte], cycle time [s], sender node, signal names."""

    name: str
    frame_id: int
    dlc: int
    cycle_time: float
    senders: tuple[str, ...]
    signals: tuple[str, ...]
    extended: bool = False


@dataclass
class DecodedFrame:
    """A received frame: ``values`` physical (choices as strings), ``counter``, ``crc_ok``."""

    name: str
    values: dict
    counter: int
    crc_ok: bool
    timestamp: float


class FrameCodec:
    """Encode/decode the frames of one DBC with counter and checksum (see the module docstring).

    Raises
    ------
    ConfigError
        The DBC does not load, breaks the layout rules, or lacks a frame/signal the mapping names.
    """

    def __init__(self, config: CanConfig, db=None):
        self.config = config
        self.db = db if db is not None else load_database(config.dbc_path())
        self.frames: dict[str, FrameSpec] = {}
        self._by_id: dict[int, FrameSpec] = {}
        self._messages = {}
        for m in self.db.messages:
            self._check_layout(m)
            spec = FrameSpec(m.name, m.frame_id, m.length, m.cycle_time / 1000.0, tuple(m.senders),
                             tuple(s.name for s in m.signals), bool(m.is_extended_frame))
            self.frames[m.name] = spec
            self._by_id[m.frame_id] = spec
            self._messages[m.name] = m
        self._check_mapping()

    # -------------------------------------------------------------------- checks
    @staticmethod
    def _check_layout(m) -> None:
        sig = {s.name: s for s in m.signals}
        where = f"can.dbc: frame {m.name}"
        crc, cnt = sig.get(CRC_SIGNAL), sig.get(COUNTER_SIGNAL)
        if crc is None or cnt is None:
            raise ConfigError("can.dbc", f"{where} needs the signals {CRC_SIGNAL} and {COUNTER_SIGNAL}")
        if not (crc.start == 0 and crc.length == 8 and crc.byte_order == "little_endian" and not crc.is_signed):
            raise ConfigError("can.dbc", f"{where}: {CRC_SIGNAL} must be the unsigned byte 0 (0|8@1+)")
        if not (cnt.start == 8 and cnt.length == 4 and cnt.byte_order == "little_endian" and not cnt.is_signed):
            raise ConfigError("can.dbc", f"{where}: {COUNTER_SIGNAL} must be bits 8..11 (8|4@1+)")
        if not m.cycle_time:
            raise ConfigError("can.dbc", f"{where} has no GenMsgCycleTime attribute")

    def _check_mapping(self) -> None:
        c = self.config

        def need(name: str, key: str, signals: Sequence[str] = ()) -> None:
            if name not in self.frames:
                raise ConfigError(key, f"frame {name!r} is not in {c.dbc}")
            missing = [s for s in signals if s not in self.frames[name].signals]
            if missing:
                raise ConfigError(key, f"frame {name} of {c.dbc} has no signal(s) {missing}")

        need(c.heartbeat, "can.heartbeat", ("State", "EStop"))
        need(c.status, "can.status", ("State", "EStop", "HeartbeatOk", "RxErrors"))
        for i, s in enumerate(c.sections):
            need(s.message, f"can.sections[{i}].message", ("Enable", "Direction", "Current"))
            m = self._messages[s.message].get_signal_by_name("Current")
            if m.maximum is not None and s.current_max > m.maximum:
                raise ConfigError(f"can.sections[{i}].current_max",
                                  f"{s.current_max} mA exceeds the DBC range of {s.message}.Current ({m.maximum})")
        for i, cyl in enumerate(c.cylinders):
            for q, sm in cyl.maps().items():
                need(sm.message, f"can.cylinders[{i}].{q}", (sm.signal,))
        for key in ("supply_pressure", "load_sensing_pressure"):
            sm = getattr(c, key)
            if sm is not None:
                need(sm.message, f"can.{key}", (sm.signal,))
        for key, sensor_frames in (("sensor", self.sensor_frames()), ("ecu_status", (c.status,))):
            limit = getattr(c.timeouts, key)
            for name in sensor_frames:
                cyc = self.frames[name].cycle_time
                if limit < 2 * cyc:
                    raise ConfigError(f"can.timeouts.{key}", f"{limit} s is less than two cycles of {name} "
                                      f"({cyc} s): a single late frame would be a fault")
        heartbeat_cycle = self.frames[c.heartbeat].cycle_time
        if c.timeouts.heartbeat < 2 * heartbeat_cycle:
            raise ConfigError("can.timeouts.heartbeat", f"{c.timeouts.heartbeat} s is less than two heartbeat "
                              f"cycles ({heartbeat_cycle} s)")
        load = self.bus_load()
        if load > c.bus.max_load:
            raise ConfigError("can.bus.max_load", f"the DBC's cyclic frames load the bus to {load:.0%} at "
                              f"{c.bus.bitrate} bit/s (worst case with bit stuffing), above {c.bus.max_load:.0%}")

    # -------------------------------------------------------------------- queries
    def sensor_frames(self) -> tuple[str, ...]:
        """Frames carrying the mapped sensor signals (in DBC order)."""
        c = self.config
        names = {sm.message for cyl in c.cylinders for sm in cyl.maps().values()}
        names |= {sm.message for sm in (c.supply_pressure, c.load_sensing_pressure) if sm is not None}
        return tuple(m for m in self.frames if m in names)

    def valve_frames(self) -> tuple[str, ...]:
        return tuple(s.message for s in self.config.sections)

    def bus_load(self) -> float:
        """Worst-case load of all cyclic frames of the DBC at the configured bitrate [-]."""
        bits_per_s = sum(frame_bits(f.dlc, f.extended) / f.cycle_time for f in self.frames.values())
        return bits_per_s / self.config.bus.bitrate

    def spec_of_id(self, frame_id: int) -> Optional[FrameSpec]:
        return self._by_id.get(frame_id)

    def signal_limits(self, message: str, signal: str) -> tuple[float, float]:
        """Physical (min, max) of a DBC signal."""
        s = self._messages[message].get_signal_by_name(signal)
        return float(s.minimum), float(s.maximum)

    def choice_value(self, message: str, signal: str, choice: str):
        """The raw-value choice named ``choice`` of a signal (for encoding it), or KeyError."""
        s = self._messages[message].get_signal_by_name(signal)
        for raw, name in (s.choices or {}).items():
            if str(name) == choice:
                return name
        raise KeyError(f"{message}.{signal} has no choice {choice!r}")

    # -------------------------------------------------------------------- encode / decode
    def encode(self, name: str, values: Mapping, counter: int, corrupt_crc: bool = False) -> bytes:
        """Payload of frame ``name`` with ``values`` (physical or choice names), the counter and its CRC.

        Raises cantools' EncodeError for a missing signal or a value outside the DBC range."""
        spec = self.frames[name]
        data = dict(values)
        data[COUNTER_SIGNAL] = counter
        data[CRC_SIGNAL] = 0
        raw = self.db.encode_message(name, data, strict=True)
        out = e2e.protect(spec.frame_id, raw)
        if corrupt_crc:
            out = bytes([out[0] ^ 0x5A]) + out[1:]
        return out

    def message(self, name: str, values: Mapping, counter: int, timestamp: float = 0.0,
                corrupt_crc: bool = False):
        """A python-can Message of frame ``name`` (see :meth:`encode`)."""
        import can

        spec = self.frames[name]
        return can.Message(arbitration_id=spec.frame_id, is_extended_id=spec.extended,
                           data=self.encode(name, values, counter, corrupt_crc), timestamp=timestamp)

    def decode(self, msg) -> Optional[DecodedFrame]:
        """Decode a received python-can Message; None for frames of other ids, error/remote frames and a
        wrong length (which is reported as a failed checksum so that the safety logic sees it)."""
        if msg.is_error_frame or msg.is_remote_frame:
            return None
        spec = self._by_id.get(msg.arbitration_id)
        if spec is None:
            return None
        data = bytes(msg.data)
        if len(data) != spec.dlc:
            return DecodedFrame(spec.name, {}, -1, False, float(msg.timestamp))
        ok = e2e.crc_ok(spec.frame_id, data)
        values = {k: (v if isinstance(v, (int, float)) else str(v))   # a choice -> its name
                  for k, v in self.db.decode_message(spec.frame_id, data, decode_choices=True).items()}
        return DecodedFrame(spec.name, values, int(values[COUNTER_SIGNAL]), ok, float(msg.timestamp))


# -------------------------------------------------------------------------------------------- valves
def normalised_opening(section: SectionMap, command: float, mode: str) -> float:
    """The section's normalised opening u ∈ [−1, 1] for a controller command (mode "spool": normalised
    spool; mode "flow": flow [m³/s], divided by the flow at full opening in its direction)."""
    if mode == "spool":
        u = command
    elif mode == "flow":
        u = command / (section.flow_extend if command >= 0 else section.flow_retract)
    else:
        raise ValueError(f"unknown command mode {mode!r} (spool | flow)")
    return -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)


@dataclass
class ValveSetpoint:
    """The solenoid output of one section: Direction choice, Current [mA], the signed opening it meters
    [-] (sign = command sign, after ramps) and whether the command was clipped at full opening."""

    direction: str
    current: float
    opening: float
    saturated: bool = False


class ValveOutput:
    """Command -> current of one section with deadband compensation and ramps (module docstring)."""

    def __init__(self, section: SectionMap):
        self.section = section
        self.metering = 0.0     # signed metering current above current_min [mA] (sign = command sign)
        self.saturated = False

    def neutral(self) -> ValveSetpoint:
        """Immediate neutral (safety): no ramp."""
        self.metering = 0.0
        return ValveSetpoint(DIRECTION_NEUTRAL, 0.0, 0.0)

    def target(self, command: float, mode: str) -> float:
        """Signed metering current [mA] the command asks for (before ramps)."""
        s = self.section
        if not math.isfinite(command):
            raise ValueError(f"valve command of {s.name} must be finite, got {command}")
        raw = command / (s.flow_extend if command >= 0 else s.flow_retract) if mode == "flow" else command
        u = normalised_opening(s, command, mode)
        self.saturated = abs(raw) > 1.0
        if u == 0.0 or abs(u) < s.command_deadband:
            return 0.0
        return u * s.span

    def update(self, command: float, mode: str, dt: float) -> ValveSetpoint:
        """Advance the ramp by ``dt`` [s] towards the command; return the output."""
        s = self.section
        goal = self.target(command, mode)
        e = self.metering
        dt = max(0.0, float(dt))
        if e != 0.0 and (goal == 0.0 or (goal > 0.0) != (e > 0.0)):
            # towards neutral first (a neutral command or a change of direction): ramp_down
            e = math.copysign(max(0.0, abs(e) - s.ramp_down * dt), e)
        elif abs(goal) > abs(e):
            e = math.copysign(min(abs(goal), abs(e) + s.ramp_up * dt), goal)
        elif goal != 0.0:
            e = math.copysign(max(abs(goal), abs(e) - s.ramp_down * dt), goal)
        else:
            e = 0.0
        self.metering = e
        if e == 0.0:
            return ValveSetpoint(DIRECTION_NEUTRAL, 0.0, 0.0, self.saturated)
        solenoid_a = (e > 0) == (s.sign > 0)
        return ValveSetpoint(DIRECTION_A if solenoid_a else DIRECTION_B, s.current_min + abs(e), e / s.span,
                             self.saturated)


def opening_of_current(section: SectionMap, direction: str, current: float) -> float:
    """Inverse of the deadband compensation: the signed normalised opening a solenoid current meters
    (the valve's current characteristic; 0 at or below current_min, ±1 at current_max and above)."""
    if direction not in (DIRECTION_A, DIRECTION_B) or current <= section.current_min:
        return 0.0
    mag = min(1.0, (current - section.current_min) / section.span)
    extends = (direction == DIRECTION_A) == (section.sign > 0)
    return mag if extends else -mag


# -------------------------------------------------------------------------------------------- sensors
def acquisition_time(values, now: float, max_age: float) -> float:
    """When a measurement assembled from ``values`` (SensorValue) was acquired [s, wall clock]: the bus
    timestamp of the oldest of their frames, at most ``now``. ``now`` itself where none has a timestamp,
    or where the oldest is more than ``max_age`` [s] old or in the future (an interface whose timestamps
    are not on the wall clock, e.g. a device's own time base; a usable measurement is never older than the
    sensor timeout)."""
    stamps = [v.timestamp for v in values if math.isfinite(v.timestamp)]
    if not stamps:
        return now
    oldest = min(stamps)
    return oldest if 0.0 <= now - oldest <= max_age else now


@dataclass
class SensorValue:
    """Newest value of one mapped sensor signal: SI ``value`` (NaN if the sensor reported an error code
    or nothing arrived yet), ``raw`` (the DBC physical value or the choice string), ``plausible``,
    bus ``timestamp`` [s] and local receive time ``received`` [s] of its frame."""

    value: float = math.nan
    raw: object = None
    plausible: bool = False
    timestamp: float = math.nan
    received: float = math.nan
    changed_at: float = math.nan    # receive time of the last change of ``raw``


@dataclass
class SensorSample:
    """Sensor state after a frame: ``stamp`` = bus timestamp of that frame [s], the assembled
    measurement (NaN where a value is missing or implausible), ``valid`` = every value present and
    plausible, and ``frame`` = name of the frame that produced it."""

    stamp: float
    measurement: CylinderMeasurement
    valid: bool
    frame: str


class SensorDecoder:
    """Sensor frames -> SI values and measurements (see the module docstring).

    Parameters
    ----------
    codec : FrameCodec
    head_area, rod_area : sequence of float
        Piston and annulus areas [m²] per cylinder in ``codec.config.names`` order (for the derived flows).
    """

    QUANTITIES = ("position", "velocity", "head_pressure", "rod_pressure")

    def __init__(self, codec: FrameCodec, head_area: Sequence[float], rod_area: Sequence[float]):
        self.codec = codec
        c = codec.config
        self.names = c.names
        n = len(self.names)
        self.head_area = np.asarray(head_area, dtype=float).reshape(-1)
        self.rod_area = np.asarray(rod_area, dtype=float).reshape(-1)
        if self.head_area.size != n or self.rod_area.size != n:
            raise ValueError(f"need {n} head and rod areas (cylinders {self.names})")
        # (frame name) -> list of (key, SensorMap, signal); key = (cylinder index or -1, quantity)
        self._routes: dict[str, list[tuple[tuple[int, str], SensorMap]]] = {}
        self.values: dict[tuple[int, str], SensorValue] = {}
        for i, name in enumerate(self.names):
            cyl = c.cylinder(name)
            for q, sm in cyl.maps().items():
                self._add((i, q), sm)
        for q in ("supply_pressure", "load_sensing_pressure"):
            sm = getattr(c, q)
            if sm is not None:
                self._add((-1, q), sm)

    def _add(self, key, sm: SensorMap) -> None:
        self._routes.setdefault(sm.message, []).append((key, sm))
        self.values[key] = SensorValue()

    @property
    def frames(self) -> tuple[str, ...]:
        return tuple(self._routes)

    def apply(self, frame: DecodedFrame, received: float) -> list[tuple[tuple[int, str], SensorValue]]:
        """Store the values of an accepted sensor frame; returns the updated (key, value) pairs."""
        out = []
        for key, sm in self._routes.get(frame.name, ()):
            raw = frame.values.get(sm.signal)
            sv = self.values[key]
            if raw != sv.raw:
                sv.changed_at = received
            sv.raw = raw
            sv.timestamp = frame.timestamp
            sv.received = received
            if isinstance(raw, (int, float)) and not isinstance(raw, bool):
                sv.value = sm.to_si(float(raw))
                sv.plausible = sm.plausible(sv.value)
            else:   # a value-table choice: the sensor's error / not-available code
                sv.value = math.nan
                sv.plausible = False
            out.append((key, sv))
        return out

    def reset(self) -> None:
        """Forget every value (after a reconnection: only fresh frames count)."""
        for k in self.values:
            self.values[k] = SensorValue()

    def _array(self, q: str, usable: bool) -> np.ndarray:
        out = np.empty(len(self.names))
        for i in range(len(self.names)):
            sv = self.values[(i, q)]
            out[i] = sv.value if (sv.plausible or not usable) else math.nan
        return out

    def _scalar(self, q: str, default: float, usable: bool) -> float:
        sv = self.values.get((-1, q))
        if sv is None:
            return default
        return sv.value if (sv.plausible or not usable) else math.nan

    def all_valid(self) -> bool:
        return all(sv.plausible for sv in self.values.values())

    def measurement(self) -> CylinderMeasurement:
        """The newest values as a measurement (NaN where missing/implausible; see the module docstring
        for the derived flows; supply/LS pressure NaN if not mapped, tank pressure from the mapping)."""
        x = self._array("position", True)
        v = self._array("velocity", True)
        p1 = self._array("head_pressure", True)
        p2 = self._array("rod_pressure", True)
        q_head = self.head_area * v
        q_rod = self.rod_area * v
        pump = float(np.sum(np.where(v > 0, q_head, -q_rod)))
        return CylinderMeasurement(position=x, velocity=v, head_pressure=p1, rod_pressure=p2, head_flow=q_head,
                                   rod_flow=q_rod,
                                   supply_pressure=self._scalar("supply_pressure", math.nan, True),
                                   tank_pressure=self.codec.config.tank_pressure, pump_flow=pump,
                                   load_sensing_pressure=self._scalar("load_sensing_pressure", math.nan, True))

    def sample(self, frame: DecodedFrame) -> SensorSample:
        return SensorSample(frame.timestamp, self.measurement(), self.all_valid(), frame.name)


@dataclass
class FrameStats:
    """Per-frame receive statistics (for diagnostics)."""

    received: int = 0
    crc_errors: int = 0
    counter_errors: int = 0
    lost: int = 0
    last_received: float = math.nan
    counter: e2e.CounterCheck = field(default_factory=e2e.CounterCheck)


class FrameIntake:
    """Acceptance of received frames by checksum, length and rolling counter — the same for the live
    bridge, the simulated ECU and a log replay.

    :meth:`accept` returns ``(frame, verdict)``: frame None for frames not watched; verdict ``ok``,
    ``lost N`` (N frames missing, accepted), or a rejection ``checksum``, ``length``, ``counter repeated``,
    ``counter wrong sequence`` (the frame must not be used).
    """

    def __init__(self, codec: FrameCodec, frames: Sequence[str], max_lost: int):
        self.codec = codec
        self.stats = {name: FrameStats(counter=e2e.CounterCheck(max_lost)) for name in frames}

    def reset(self) -> None:
        """Resynchronise every counter (after a timeout or a reconnection)."""
        for st in self.stats.values():
            st.counter.reset()

    def reset_frame(self, name: str) -> None:
        self.stats[name].counter.reset()

    def accept(self, msg, received: float = math.nan):
        frame = self.codec.decode(msg)
        if frame is None or frame.name not in self.stats:
            return None, ""
        st = self.stats[frame.name]
        if not frame.values:
            st.crc_errors += 1
            return frame, "length"
        if not frame.crc_ok:
            st.crc_errors += 1
            return frame, "checksum"
        before = st.counter.lost
        res = st.counter.update(frame.counter)
        if not res.acceptable:
            st.counter_errors += 1
            return frame, f"counter {res.value}"
        st.received += 1
        st.last_received = received
        if res is e2e.CounterResult.LOST:
            n = st.counter.lost - before
            st.lost += n
            return frame, f"lost {n}"
        return frame, "ok"
