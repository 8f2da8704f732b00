"""Safety logic of the CAN hardware bridge as a plain state machine (no ROS import, no bus access).

The bridge feeds it events (frames accepted or rejected, ECU status, bus events, e-stop, valve commands)
and calls :meth:`SafetyMonitor.evaluate` once per update with the time ``now`` [s] (any monotonic clock;
tests drive it with a synthetic one). Valves are live only in state ENABLED and only with a fresh valid
command; everywhere else the bridge sends neutral frames (Enable 0, Direction NEUTRAL, Current 0).

States (:class:`BridgeState`, also sent in the heartbeat frame)::

    INIT ──bus open──▶ WAITING ──all enable conditions hold for enable_delay──▶ ENABLED
                          ▲  ▲                                                  │ any condition
                          │  └──── latch_faults false: no condition for ───┐    ▼
                          │        recovery_time                           └── FAULT ◀─┐
                          └──── latch_faults true: reset() with no condition ──┘       │
    any ──bus off / closed / send error──▶ BUS_OFF ──reopened / restarted──▶ WAITING or FAULT (if it
    happened while ENABLED and faults latch)
    any ──e-stop (bridge input or the ECU's e-stop input)──▶ ESTOP ──released──▶ WAITING (or FAULT if latched)

Enable conditions (checked before the valves are enabled; while ENABLED any of them is a fault):

- the bus is open and error-active (error-passive counts when ``safety.error_passive`` is ``neutral``);
- the ECU status frame is fresh (age ≤ ``timeouts.ecu_status``), its checksum and counter good, its state
  READY or ACTIVE, and it reports valid bridge heartbeats (HeartbeatOk);
- every sensor frame is fresh (age ≤ ``timeouts.sensor``) and no sensor or status frame failed its
  checksum or counter within the last ``timeouts.sensor``;
- every sensor value is plausible: no error code, inside its configured range;
- no position sensor is stuck: its raw value unchanged for ``safety.stuck_time`` while motion is expected
  (the section's output opening ≥ ``safety.stuck_opening`` and the cylinder farther than
  ``safety.end_margin`` from the end stop it is driven into, or |measured velocity| ≥
  ``safety.stuck_velocity``). A cylinder that stalls against a load with its valve open is reported the
  same way: both are a reason to stop.
- no e-stop is active (this gives the ESTOP state rather than a condition).

A command older than ``timeouts.command`` is not a fault: the valves are neutral until a fresh one comes.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

from ehm.hardware.config import CanConfig
from ehm.hardware.diagnostics import Diagnostic, Level


class BridgeState(enum.IntEnum):
    INIT = 0
    WAITING = 1
    ENABLED = 2
    FAULT = 3
    ESTOP = 4
    BUS_OFF = 5


#: ECU states (the ECU_Status.State value table) in which the bridge may enable the valves.
ECU_USABLE_STATES = ("READY", "ACTIVE")


@dataclass(frozen=True)
class Condition:
    """A reason not to drive the valves: ``part`` (diagnostic name suffix), ``message``, ``values``."""

    part: str
    message: str
    values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Transition:
    time: float
    old: BridgeState
    new: BridgeState
    reason: str


class SafetyMonitor:
    """See the module docstring.

    Parameters
    ----------
    config : CanConfig
    sensor_frames : sequence of str
        The DBC frames carrying sensor signals (each must stay fresh).
    strokes : sequence of float
        Stroke [m] of each cylinder (``config.names`` order), for the end-stop exclusion of the stuck check.
    """

    def __init__(self, config: CanConfig, sensor_frames: Sequence[str], strokes: Sequence[float]):
        self.config = config
        self.names = config.names
        self.sensor_frames = tuple(sensor_frames)
        self.strokes = tuple(float(s) for s in strokes)
        if len(self.strokes) != len(self.names):
            raise ValueError(f"need {len(self.names)} strokes")
        self.state = BridgeState.INIT
        self.transitions: list[Transition] = []
        self.fault_reason = ""
        self._latched: Optional[str] = None
        self._ok_since: Optional[float] = None
        self._clear_since: Optional[float] = None
        self._last_frame: dict[str, float] = {}
        self._rejections: dict[str, tuple[float, str]] = {}
        self.rejected_frames: dict[str, int] = {}
        self.lost_frames: dict[str, int] = {}
        self._status: dict = {}
        self._status_time = -math.inf
        self.bus_open = False
        self.bus_condition = "closed"          # closed | active | passive | bus_off
        self.bus_detail = ""
        self.estop = False
        self._expect_since: list[Optional[float]] = [None] * len(self.names)
        self.stuck = [False] * len(self.names)
        self._last_command: Optional[float] = None
        self.commands_rejected = 0
        self.last_rejected_command = ""
        self.conditions: list[Condition] = []

    # ------------------------------------------------------------------ events
    def frame_received(self, name: str, now: float) -> None:
        self._last_frame[name] = now

    def frame_rejected(self, name: str, reason: str, now: float) -> None:
        self._rejections[name] = (now, reason)
        self.rejected_frames[name] = self.rejected_frames.get(name, 0) + 1

    def frames_lost(self, name: str, n: int) -> None:
        self.lost_frames[name] = self.lost_frames.get(name, 0) + n

    def ecu_status(self, values: Mapping, now: float) -> None:
        self._status = dict(values)
        self._status_time = now

    def bus_event(self, kind: str, now: float, detail: str = "") -> None:
        """``kind``: open | closed | active | passive | bus_off (closed/bus_off: no traffic possible)."""
        if kind == "open":
            self.bus_open = True
            self.bus_condition = "active"
            self.forget_frames()
        elif kind == "closed":
            self.bus_open = False
            self.bus_condition = "closed"
        elif kind in ("active", "passive", "bus_off"):
            if kind == "active" and self.bus_condition == "bus_off":
                self.forget_frames()   # after a restart only fresh frames count
            self.bus_condition = kind
        else:
            raise ValueError(f"unknown bus event {kind!r}")
        self.bus_detail = detail

    def frame_age(self, name: str, now: float) -> float:
        """Time since frame ``name`` was last accepted [s] (inf if not since the bus opened)."""
        t = self._last_frame.get(name)
        return math.inf if t is None else now - t

    def forget_frames(self) -> None:
        self._last_frame.clear()
        self._status = {}
        self._status_time = -math.inf

    def set_estop(self, active: bool) -> None:
        self.estop = bool(active)

    def command_received(self, now: float) -> None:
        self._last_command = now

    def command_rejected(self, reason: str) -> None:
        self.commands_rejected += 1
        self.last_rejected_command = reason

    def command_fresh(self, now: float) -> bool:
        return self._last_command is not None and now - self._last_command <= self.config.timeouts.command

    def command_age(self, now: float) -> float:
        return math.inf if self._last_command is None else now - self._last_command

    def reset(self, now: float) -> tuple[bool, str]:
        """Acknowledge a latched fault. Refused (False, reason) while a condition is still present."""
        if self.state != BridgeState.FAULT:
            return True, f"nothing to reset (state {self.state.name})"
        if self.conditions:
            return False, "fault still present: " + self.conditions[0].message
        self._latched = None
        self._go(BridgeState.WAITING, now, "fault reset")
        return True, "fault reset"

    @property
    def output_enabled(self) -> bool:
        return self.state == BridgeState.ENABLED

    # ------------------------------------------------------------------ conditions
    def _sensor_conditions(self, now: float, values: Mapping, openings: Sequence[float]) -> list[Condition]:
        cfg = self.config
        out = []
        t_sensor = cfg.timeouts.sensor
        for name in self.sensor_frames:
            t = self._last_frame.get(name)
            if t is None:
                out.append(Condition(f"frames/{name}", f"no {name} frame received"))
            elif now - t > t_sensor:
                out.append(Condition(f"frames/{name}", f"{name} late: {1e3 * (now - t):.1f} ms old "
                                     f"(timeout {1e3 * t_sensor:.0f} ms)", {"age_ms": f"{1e3 * (now - t):.1f}"}))
        for name, (t, reason) in self._rejections.items():
            if now - t <= t_sensor:
                out.append(Condition(f"frames/{name}", f"{name} rejected: {reason}",
                                     {"rejected": str(self.rejected_frames.get(name, 0))}))
        for (i, q), sv in values.items():
            if sv.raw is None or sv.plausible:
                continue
            who = self.names[i] if i >= 0 else "system"
            if isinstance(sv.raw, str):
                msg = f"{who} {q} sensor reports {sv.raw}"
            else:
                sm = cfg.cylinder(who).maps()[q] if i >= 0 else getattr(cfg, q)
                msg = f"{who} {q} {sv.value:.6g} out of range [{sm.range[0]:.6g}, {sm.range[1]:.6g}]"
            out.append(Condition(f"cylinder/{who}", msg, {q: f"{sv.value:.6g}"}))
        s = cfg.safety
        for i, name in enumerate(self.names):
            pos, vel = values.get((i, "position")), values.get((i, "velocity"))
            self.stuck[i] = False
            if pos is None or pos.raw is None or not math.isfinite(pos.changed_at):
                self._expect_since[i] = None
                continue
            u = openings[i] if i < len(openings) else 0.0
            x = pos.value
            into_end = (u > 0 and x >= self.strokes[i] - s.end_margin) or (u < 0 and x <= s.end_margin)
            expected = (abs(u) >= s.stuck_opening and not into_end) or \
                (vel is not None and vel.plausible and abs(vel.value) >= s.stuck_velocity)
            if not expected:
                self._expect_since[i] = None
                continue
            if self._expect_since[i] is None:
                self._expect_since[i] = now
            since = max(self._expect_since[i], pos.changed_at)
            if now - since >= s.stuck_time:
                self.stuck[i] = True
                out.append(Condition(f"cylinder/{name}", f"{name} position sensor stuck (or cylinder stalled): "
                                     f"no change for {now - since:.3f} s while motion is expected "
                                     f"(opening {u:+.3f}, velocity {vel.value if vel else math.nan:+.4f} m/s)",
                                     {"position": f"{x:.6f}", "opening": f"{u:+.4f}"}))
        return out

    def _ecu_conditions(self, now: float) -> list[Condition]:
        cfg = self.config
        age = now - self._status_time
        if not self._status:
            return [Condition("ecu", f"no {cfg.status} frame received")]
        out = []
        if age > cfg.timeouts.ecu_status:
            out.append(Condition("ecu", f"{cfg.status} late: {1e3 * age:.1f} ms old "
                                 f"(timeout {1e3 * cfg.timeouts.ecu_status:.0f} ms)"))
        state = str(self._status.get("State"))
        if state not in ECU_USABLE_STATES:
            out.append(Condition("ecu", f"ECU state {state}", {"ecu_state": state}))
        if not self._status.get("HeartbeatOk"):
            out.append(Condition("ecu", "ECU receives no valid bridge heartbeat"))
        return out

    def _bus_conditions(self) -> list[Condition]:
        if self.bus_condition == "passive" and self.config.safety.error_passive == "neutral":
            return [Condition("bus", f"CAN controller error-passive {self.bus_detail}".strip())]
        return []

    def ecu_estop(self) -> bool:
        return bool(self._status.get("EStop")) if self._status else False

    # ------------------------------------------------------------------ evaluation
    def _go(self, new: BridgeState, now: float, reason: str) -> None:
        if new != self.state:
            self.transitions.append(Transition(now, self.state, new, reason))
            self.state = new

    def evaluate(self, now: float, values: Mapping, openings: Sequence[float]) -> BridgeState:
        """Update the state at time ``now`` [s] from the newest sensor ``values`` ({(cylinder index or −1,
        quantity): SensorValue}) and the sections' output ``openings`` [-]."""
        conds = self._bus_conditions() + self._ecu_conditions(now) + self._sensor_conditions(now, values, openings)
        self.conditions = conds
        st = self.state
        latch = self.config.safety.latch_faults
        if not self.bus_open or self.bus_condition == "bus_off":
            if st == BridgeState.ENABLED and latch:
                self._latched = f"bus {self.bus_condition} while enabled"
            if st == BridgeState.ENABLED:
                self.fault_reason = f"bus {self.bus_condition} {self.bus_detail}".strip()
            self._ok_since = None
            self._go(BridgeState.BUS_OFF, now, f"bus {self.bus_condition} {self.bus_detail}".strip())
            return self.state
        if self.estop or self.ecu_estop():
            self._ok_since = None
            self._go(BridgeState.ESTOP, now, "e-stop (bridge)" if self.estop else "e-stop (ECU input)")
            return self.state
        if st in (BridgeState.ESTOP, BridgeState.BUS_OFF, BridgeState.INIT):
            if self._latched:
                self._go(BridgeState.FAULT, now, self._latched)
            else:
                self._go(BridgeState.WAITING, now, "bus open" if st != BridgeState.ESTOP else "e-stop released")
            st = self.state
        if st == BridgeState.ENABLED:
            if conds:
                self.fault_reason = conds[0].message
                if latch:
                    self._latched = self.fault_reason
                self._clear_since = None
                self._go(BridgeState.FAULT, now, self.fault_reason)
            return self.state
        if st == BridgeState.FAULT:
            if latch:
                return self.state
            if conds:
                self._clear_since = None
            elif self._clear_since is None:
                self._clear_since = now
            elif now - self._clear_since >= self.config.safety.recovery_time:
                self._go(BridgeState.WAITING, now, f"no fault for {self.config.safety.recovery_time} s")
            if self.state == BridgeState.FAULT:
                return self.state
        # WAITING
        if conds:
            self._ok_since = None
            return self.state
        if self._ok_since is None:
            self._ok_since = now
        if now - self._ok_since >= self.config.safety.enable_delay:
            self._go(BridgeState.ENABLED, now, "enable conditions hold")
        return self.state

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self, now: float, hardware_id: str = "") -> list[Diagnostic]:
        """The current diagnostics: the bridge state, then one per condition part, the command, the bus."""
        hw = hardware_id
        st = self.state
        out = []
        if st == BridgeState.ENABLED:
            out.append(Diagnostic(Level.OK, "can_bridge/state", "valves enabled", hw))
        elif st == BridgeState.FAULT:
            msg = f"FAULT, valves neutral: {self.fault_reason}"
            if self.config.safety.latch_faults:
                msg += " (latched: reset needed)"
            out.append(Diagnostic(Level.ERROR, "can_bridge/state", msg, hw))
        elif st == BridgeState.ESTOP:
            out.append(Diagnostic(Level.WARN, "can_bridge/state", "e-stop active: valves neutral", hw,
                                  {"bridge_estop": str(self.estop), "ecu_estop": str(self.ecu_estop())}))
        elif st == BridgeState.BUS_OFF:
            out.append(Diagnostic(Level.ERROR, "can_bridge/state",
                                  f"bus {self.bus_condition}: valves neutral, reconnecting", hw))
        else:
            why = self.conditions[0].message if self.conditions else "enable delay running"
            out.append(Diagnostic(Level.WARN, "can_bridge/state", f"{st.name}: valves neutral ({why})", hw))
        level = Level.ERROR if st in (BridgeState.ENABLED, BridgeState.FAULT) else Level.WARN
        for c in self.conditions:
            out.append(Diagnostic(level, f"can_bridge/{c.part}", c.message, hw,
                                  {k: str(v) for k, v in c.values.items()}))
        age = self.command_age(now)
        cvals = {"age_ms": f"{1e3 * age:.1f}" if math.isfinite(age) else "never",
                 "rejected": str(self.commands_rejected)}
        if self.last_rejected_command:
            cvals["last_rejected"] = self.last_rejected_command
        if st == BridgeState.ENABLED and not self.command_fresh(now):
            out.append(Diagnostic(Level.WARN, "can_bridge/command",
                                  f"no valid valve command for {age:.3f} s: valves neutral", hw, cvals))
        else:
            out.append(Diagnostic(Level.OK, "can_bridge/command", "valve commands", hw, cvals))
        lost = sum(self.lost_frames.values())
        if lost:
            out.append(Diagnostic(Level.WARN, "can_bridge/frames", f"{lost} frames lost (counter gaps)", hw,
                                  {k: str(v) for k, v in self.lost_frames.items()}))
        return out
