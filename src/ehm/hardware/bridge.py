"""The CAN hardware bridge core: valve commands in, sensor samples out, over a python-can bus (no ROS).

It fulfils the actuation layer's contract on a machine: it takes the controller's valve commands
(:meth:`CanBridge.set_command`, mirroring ehm_msgs/ValveCommand), sends per-section spool frames at the
DBC's cycle times (:class:`ehm.hardware.codec.ValveOutput`: deadband compensation, current limits,
ramps), sends its heartbeat, decodes the sensor and ECU status frames into samples
(:class:`ehm.hardware.codec.SensorDecoder`) and runs the safety logic
(:class:`ehm.hardware.safety.SafetyMonitor`). A node calls :meth:`CanBridge.update` at its control rate
with a monotonic ``now`` [s] (tests pass a synthetic clock) and publishes :meth:`CanBridge.measurement`
and :meth:`CanBridge.diagnostics`.

Neutral frames (Enable 0, Direction NEUTRAL, Current 0) go out on every cycle while the valves are not
live, and at once — not at the next cycle — in the update in which the valves stop being live.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from ehm.hardware.codec import DIRECTION_NEUTRAL, FrameCodec, FrameIntake, SensorDecoder, SensorSample, ValveOutput
from ehm.hardware.config import CanConfig
from ehm.hardware.diagnostics import Diagnostic, Level
from ehm.hardware.e2e import RollingCounter
from ehm.hardware.link import CanLink, open_bus
from ehm.hardware.safety import BridgeState, SafetyMonitor

#: Samples kept in :attr:`CanBridge.samples` (the newest ones; a node reads them every tick).
SAMPLE_BUFFER = 10000


@dataclass
class BridgeStatus:
    """Result of one update: state, whether the valves are live, samples decoded in this update and the
    frames they came in."""

    state: BridgeState
    valves_live: bool
    new_samples: int
    frames: frozenset = frozenset()     # names of the sensor frames accepted in this update


class CanBridge:
    """See the module docstring.

    Parameters
    ----------
    config : CanConfig
    head_area, rod_area, strokes : sequence of float
        Per cylinder in ``config.names`` order [m², m², m] (derived flows, stuck check's end stops).
    bus_factory : callable, optional
        ``factory(BusParams) -> can.BusABC`` (default :func:`ehm.hardware.link.open_bus`).
    codec : FrameCodec, optional
        A codec already built for ``config`` (saves loading the DBC again).
    """

    def __init__(self, config: CanConfig, head_area: Sequence[float], rod_area: Sequence[float],
                 strokes: Sequence[float], bus_factory: Callable = open_bus, codec: Optional[FrameCodec] = None):
        self.config = config
        self.codec = codec or FrameCodec(config)
        self.names = config.names
        self.decoder = SensorDecoder(self.codec, head_area, rod_area)
        self.sensor_frames = self.codec.sensor_frames()
        self.safety = SafetyMonitor(config, self.sensor_frames, strokes)
        self.intake = FrameIntake(self.codec, self.sensor_frames + (config.status,), config.safety.max_lost_frames)
        self.link = CanLink(config.bus, config.timeouts.reconnect, bus_factory)
        self.outputs = [ValveOutput(s) for s in config.sections]
        self.setpoints = [o.neutral() for o in self.outputs]
        self._counters = {name: RollingCounter() for name in self.codec.valve_frames() + (config.heartbeat,)}
        self._due: dict[str, float] = {}
        self._last_sent: dict[str, float] = {}
        self._command = np.zeros(len(self.names))
        self._live = False
        self.samples: collections.deque[SensorSample] = collections.deque(maxlen=SAMPLE_BUFFER)
        self.on_sample: list[Callable[[SensorSample], None]] = []
        #: keep a SensorSample per accepted frame in :attr:`samples` and call :attr:`on_sample` (tests,
        #: replay comparisons); a node that reads :meth:`measurement` once per period turns it off: a
        #: sample assembles a whole measurement per frame, a cost that grows with a backlog of frames
        self.record_samples = True
        self.sent = collections.Counter()
        self.now = -math.inf

    # ------------------------------------------------------------------ inputs
    def set_command(self, names: Sequence[str], command: Sequence[float], mode: str, now: float) -> None:
        """Take a valve command (ValveCommand fields). A bad one is refused with ValueError and counted;
        it does not refresh the command timeout.

        Raises
        ------
        ValueError
            Wrong mode, names that are not the sections (any order), wrong length, non-finite values.
        """
        try:
            if mode != self.config.command_mode:
                raise ValueError(f"valve command mode {mode!r}, this machine takes {self.config.command_mode!r}")
            names = list(names)
            values = np.asarray(command, dtype=float).reshape(-1)
            if len(names) != len(self.names) or sorted(names) != sorted(self.names):
                raise ValueError(f"valve command names {names} must be the sections {list(self.names)}")
            if values.size != len(names):
                raise ValueError(f"valve command has {values.size} values for {len(names)} names")
            if not np.all(np.isfinite(values)):
                raise ValueError(f"valve command must be finite, got {values.tolist()}")
        except (ValueError, TypeError) as exc:
            self.safety.command_rejected(str(exc))
            raise ValueError(str(exc)) from exc
        idx = [names.index(n) for n in self.names]
        self._command = values[idx]
        self.safety.command_received(now)

    def set_estop(self, active: bool) -> None:
        """The control side's e-stop (valves neutral while active; enabling again needs the checks)."""
        self.safety.set_estop(active)

    def reset(self, now: float) -> tuple[bool, str]:
        """Acknowledge a latched fault (refused while a fault condition persists)."""
        return self.safety.reset(now)

    # ------------------------------------------------------------------ cycle
    def _bus_events(self, now: float) -> None:
        for kind, detail in self.link.take_events():
            if kind in ("open", "closed") or (kind == "active" and self.safety.bus_condition == "bus_off"):
                self.decoder.reset()
                self.intake.reset()
                self._due.clear()
            self.safety.bus_event(kind, now, detail)

    def update(self, now: float) -> BridgeStatus:
        """One bridge cycle at time ``now`` [s]: receive, check, decide, transmit."""
        self.now = now
        self.link.ensure_open(now)
        msgs = self.link.receive(now)
        self._bus_events(now)
        n_new = 0
        arrived: set[str] = set()
        for msg in msgs:
            frame, verdict = self.intake.accept(msg, now)
            if frame is None:
                continue
            if verdict not in ("ok",) and not verdict.startswith("lost"):
                self.safety.frame_rejected(frame.name, verdict, now)
                continue
            if verdict.startswith("lost"):
                self.safety.frames_lost(frame.name, int(verdict.split()[1]))
            self.safety.frame_received(frame.name, now)
            if frame.name == self.config.status:
                self.safety.ecu_status(frame.values, now)
                continue
            self.decoder.apply(frame, now)
            n_new += 1
            arrived.add(frame.name)
            if self.record_samples:
                sample = self.decoder.sample(frame)
                self.samples.append(sample)
                for cb in self.on_sample:
                    cb(sample)
        openings = [o.metering / o.section.span for o in self.outputs]
        self.safety.evaluate(now, self.decoder.values, openings)
        live = self.safety.output_enabled and self.safety.command_fresh(now)
        if self.link.is_open:
            self._transmit(now, live)
        self._bus_events(now)   # a send may have failed the bus
        self._live = live and self.link.is_open
        return BridgeStatus(self.safety.state, self._live, n_new, frozenset(arrived))

    def _transmit(self, now: float, live: bool) -> None:
        cfg = self.config
        stop_now = self._live and not live
        for i, (sec, out) in enumerate(zip(cfg.sections, self.outputs)):
            name = sec.message
            due = self._due.get(name, now)
            if now < due and not stop_now:
                continue
            cycle = self.codec.frames[name].cycle_time
            dt = min(now - self._last_sent.get(name, now), 2 * cycle)
            if live:
                sp = out.update(float(self._command[i]), cfg.command_mode, dt)
            else:
                sp = out.neutral()
            self.setpoints[i] = sp
            values = {"Enable": int(live), "Direction": sp.direction, "Current": round(sp.current, 1)}
            if not self._send(name, values, now):
                return
            self._last_sent[name] = now
            self._due[name] = due + cycle if due + cycle > now else now + cycle
        name = cfg.heartbeat
        due = self._due.get(name, now)
        if now >= due:
            state = self.safety.state
            if self._send(name, {"State": int(state), "EStop": int(self.safety.estop)}, now):
                self._due[name] = due + self.codec.frames[name].cycle_time
                if self._due[name] <= now:
                    self._due[name] = now + self.codec.frames[name].cycle_time

    def _send(self, name: str, values: dict, now: float) -> bool:
        msg = self.codec.message(name, values, self._counters[name].next(), timestamp=now)
        ok = self.link.send(msg, now)
        if ok:
            self.sent[name] += 1
        return ok

    # ------------------------------------------------------------------ outputs
    @property
    def state(self) -> BridgeState:
        return self.safety.state

    @property
    def valves_live(self) -> bool:
        return self._live

    def measurement(self):
        """The newest sensor values as a CylinderMeasurement (NaN where missing or implausible)."""
        return self.decoder.measurement()

    def sensor_age(self, now: float) -> float:
        """Age of the oldest of the newest sensor frames [s] (inf while one has not arrived since the bus
        opened): the measurement is no older than this."""
        return max((self.safety.frame_age(n, now) for n in self.sensor_frames), default=math.inf)

    def measurement_usable(self, now: float) -> bool:
        """Whether :meth:`measurement` is complete, plausible and fresh: every sensor frame at most
        ``timeouts.sensor`` old and every mapped sensor value plausible."""
        return self.sensor_age(now) <= self.config.timeouts.sensor and self.decoder.all_valid()

    def valve_openings(self) -> np.ndarray:
        """Signed normalised opening of each section as sent last [-]."""
        return np.array([sp.opening for sp in self.setpoints])

    def diagnostics(self) -> list[Diagnostic]:
        """Safety diagnostics plus the bus and ECU details at the last update's time."""
        now = self.now
        hw = f"{self.config.bus.interface}:{self.config.bus.channel}"
        out = self.safety.diagnostics(now, hw)
        lk = self.link
        bus_vals = {"controller": lk.controller, "reconnects": str(lk.reconnects), "failures": str(lk.failures),
                    "tx_errors": str(lk.tx_errors), "bus_load_worst_case": f"{self.codec.bus_load():.3f}"}
        if lk.last_error:
            bus_vals["last_error"] = lk.last_error
        if not lk.is_open:
            out.append(Diagnostic(Level.ERROR, "can_bridge/bus", f"bus closed: {lk.last_error}", hw, bus_vals))
        elif lk.controller == "passive":
            out.append(Diagnostic(Level.WARN, "can_bridge/bus", "controller error-passive", hw, bus_vals))
        else:
            out.append(Diagnostic(Level.OK, "can_bridge/bus", "bus open", hw, bus_vals))
        for name, st in self.intake.stats.items():
            age = now - st.last_received if math.isfinite(st.last_received) else math.inf
            vals = {"received": str(st.received), "checksum_errors": str(st.crc_errors),
                    "counter_errors": str(st.counter_errors), "lost": str(st.lost),
                    "age_ms": f"{1e3 * age:.1f}" if math.isfinite(age) else "never"}
            level = Level.OK if st.crc_errors == 0 and st.counter_errors == 0 else Level.WARN
            out.append(Diagnostic(level, f"can_bridge/rx/{name}", "frame statistics", hw, vals))
        return out

    def neutral_sent(self) -> bool:
        """Whether the last frame of every section was neutral."""
        return all(sp.direction == DIRECTION_NEUTRAL and sp.current == 0.0 for sp in self.setpoints)

    def close(self) -> None:
        """Send neutral frames once (if the bus is open) and close the bus."""
        if self.link.is_open:
            for sec, out in zip(self.config.sections, self.outputs):
                out.neutral()
                self._send(sec.message, {"Enable": 0, "Direction": DIRECTION_NEUTRAL, "Current": 0.0}, self.now)
        self.link.close()
