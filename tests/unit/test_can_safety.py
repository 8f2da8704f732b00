"""The bridge's safety state machine (ehm.hardware.safety) driven by synthetic events and a synthetic clock."""

from __future__ import annotations

import pytest

from ehm.config import load_yaml
from ehm.hardware.codec import SensorValue
from ehm.hardware.config import can_config_from_mapping
from ehm.hardware.diagnostics import Level
from ehm.hardware.safety import BridgeState, SafetyMonitor
from ehm.sim.scenario import deep_merge

FRAMES = ("Pressure_Cylinder", "Position_Cylinder")
OK_STATUS = {"State": "READY", "EStop": 0, "HeartbeatOk": 1, "RxErrors": 0}


class Feed:
    """A healthy rig seen by the monitor: frames every ms, position moving with the opening."""

    def __init__(self, patch=None):
        cfg = can_config_from_mapping(deep_merge(load_yaml("config/machine/single_cylinder.yaml")["can"], patch or {}))
        self.cfg = cfg
        self.mon = SafetyMonitor(cfg, FRAMES, [0.5])
        self.t = 0.0
        self.x = 0.1
        self.opening = 0.0
        self.moving = True
        self.status = dict(OK_STATUS)
        self.values = {(0, q): SensorValue() for q in ("position", "velocity", "head_pressure", "rod_pressure")}
        self.values[(-1, "supply_pressure")] = SensorValue()
        self.frames = set(FRAMES)
        self.hooks = []
        self.mon.bus_event("open", 0.0)

    def tick(self, n=1, dt=0.001):
        for _ in range(n):
            self.t += dt
            for f in self.frames:
                self.mon.frame_received(f, self.t)
            self.mon.ecu_status(self.status, self.t)
            for hook in self.hooks:
                hook(self)
            if self.moving:
                self.x += 0.05 * self.opening * dt
            self._set((0, "position"), round(self.x * 1e6) / 1e6)
            self._set((0, "velocity"), 0.05 * self.opening if self.moving else 0.0)
            for q in ("head_pressure", "rod_pressure"):
                self._set((0, q), 3.0e6)
            self._set((-1, "supply_pressure"), 1.0e7)
            self.mon.command_received(self.t)
            self.mon.evaluate(self.t, self.values, [self.opening])
        return self.mon.state

    def _set(self, key, value, plausible=True):
        sv = self.values[key]
        if sv.raw != value:
            sv.changed_at = self.t
        sv.raw, sv.value, sv.plausible, sv.received = value, value, plausible, self.t

    def enabled(self):
        self.tick(100)
        assert self.mon.state == BridgeState.ENABLED
        return self


def test_enables_only_after_all_checks_held_for_the_enable_delay():
    f = Feed()
    f.tick(1)
    assert f.mon.state == BridgeState.WAITING
    f.tick(int(f.cfg.safety.enable_delay / 0.001) - 2)
    assert f.mon.state == BridgeState.WAITING
    f.tick(3)
    assert f.mon.state == BridgeState.ENABLED
    assert [d.level for d in f.mon.diagnostics(f.t) if d.name == "can_bridge/state"] == [Level.OK]


@pytest.mark.parametrize("break_it, text", [
    (lambda f: f.frames.discard("Position_Cylinder"), "Position_Cylinder"),
    (lambda f: f.status.update(HeartbeatOk=0), "no valid bridge heartbeat"),
    (lambda f: f.status.update(State="HEARTBEAT_LOST"), "ECU state HEARTBEAT_LOST"),
    (lambda f: f.mon.frame_rejected("Pressure_Cylinder", "checksum", f.t), "Pressure_Cylinder rejected: checksum"),
    (lambda f: f.mon.frame_rejected("ECU_Status", "counter repeated", f.t), "ECU_Status rejected: counter repeated"),
    (lambda f: f.mon.bus_event("passive", f.t, "error frame"), "error-passive"),
])
def test_each_condition_blocks_enabling_and_faults_an_enabled_bridge(break_it, text):
    f = Feed()
    f.hooks.append(break_it)            # the condition persists
    f.tick(200)
    assert f.mon.state == BridgeState.WAITING
    assert any(text in c.message for c in f.mon.conditions), [c.message for c in f.mon.conditions]
    f = Feed().enabled()
    f.hooks.append(break_it)
    t0 = f.t
    f.tick(int(f.cfg.timeouts.command / 0.001))
    assert f.mon.state == BridgeState.FAULT
    assert text in f.mon.fault_reason
    first = next(tr for tr in f.mon.transitions if tr.new == BridgeState.FAULT)
    assert first.time - t0 <= f.cfg.timeouts.command        # neutral within one command timeout
    assert any(d.level == Level.ERROR and text in d.message for d in f.mon.diagnostics(f.t))


def test_error_passive_can_be_a_warning_only():
    f = Feed({"safety": {"error_passive": "warn"}}).enabled()
    f.mon.bus_event("passive", f.t)
    f.tick(100)
    assert f.mon.state == BridgeState.ENABLED


def test_out_of_range_and_error_code():
    f = Feed().enabled()
    f.tick(1)
    f.values[(0, "head_pressure")].plausible = False
    f.mon.evaluate(f.t, f.values, [0.0])
    assert f.mon.state == BridgeState.FAULT and "head_pressure" in f.mon.fault_reason


def test_stuck_position_is_detected_after_stuck_time_while_the_valve_is_open():
    f = Feed().enabled()
    f.opening = 0.3
    f.tick(500)
    assert f.mon.state == BridgeState.ENABLED                 # moving: never stuck
    f.moving = False                                          # frozen position, zero velocity
    t0 = f.t
    while f.mon.state == BridgeState.ENABLED:
        f.tick(1)
    assert f.t - t0 == pytest.approx(f.cfg.safety.stuck_time, abs=0.0015)
    assert "stuck" in f.mon.fault_reason


@pytest.mark.parametrize("opening, x", [(0.01, 0.2), (0.3, 0.4995), (-0.3, 0.0005)])
def test_no_stuck_verdict_when_no_motion_is_expected(opening, x):
    # below stuck_opening, or driven into an end stop within end_margin: a still cylinder is right
    f = Feed().enabled()
    f.moving, f.opening, f.x = False, opening, x
    f.tick(1000)
    assert f.mon.state == BridgeState.ENABLED


def test_velocity_without_position_change_is_stuck():
    f = Feed().enabled()
    f.moving = False
    f.opening = 0.0
    f.tick(10)
    for _ in range(150):
        f.t += 0.001
        for fr in FRAMES:
            f.mon.frame_received(fr, f.t)
        f.mon.ecu_status(OK_STATUS, f.t)
        f._set((0, "velocity"), 0.02 + 1e-6 * f.t)              # the sensor says 20 mm/s, position frozen
        f.mon.evaluate(f.t, f.values, [0.0])
    assert f.mon.state == BridgeState.FAULT and "stuck" in f.mon.fault_reason


def test_latched_fault_needs_a_reset_after_the_condition_cleared():
    f = Feed().enabled()
    f.frames.discard("Position_Cylinder")
    f.tick(40)
    assert f.mon.state == BridgeState.FAULT
    ok, why = f.mon.reset(f.t)
    assert not ok and "Position_Cylinder late" in why
    f.frames.add("Position_Cylinder")
    f.tick(1000)
    assert f.mon.state == BridgeState.FAULT                    # latched
    ok, _ = f.mon.reset(f.t)
    assert ok and f.mon.state == BridgeState.WAITING
    f.tick(100)
    assert f.mon.state == BridgeState.ENABLED


def test_unlatched_fault_recovers_after_recovery_time():
    f = Feed({"safety": {"latch_faults": False, "recovery_time": 0.2}}).enabled()
    f.frames.discard("Position_Cylinder")
    f.tick(40)
    assert f.mon.state == BridgeState.FAULT
    f.frames.add("Position_Cylinder")
    f.tick(150)
    assert f.mon.state == BridgeState.FAULT
    f.tick(200)
    assert f.mon.state == BridgeState.ENABLED


@pytest.mark.parametrize("source", ["bridge", "ecu"])
def test_estop_stops_and_release_needs_the_enable_checks(source):
    f = Feed().enabled()
    if source == "bridge":
        f.mon.set_estop(True)
    else:
        f.status["EStop"] = 1
    f.tick(20)
    assert f.mon.state == BridgeState.ESTOP
    f.mon.set_estop(False)
    f.status["EStop"] = 0
    f.tick(20)
    assert f.mon.state == BridgeState.WAITING
    f.tick(60)
    assert f.mon.state == BridgeState.ENABLED


def test_bus_off_while_enabled_latches():
    f = Feed().enabled()
    f.mon.bus_event("bus_off", f.t, "error frame")
    f.tick(1)
    assert f.mon.state == BridgeState.BUS_OFF
    f.mon.bus_event("active", f.t, "restarted")
    f.tick(100)
    assert f.mon.state == BridgeState.FAULT and "bus bus_off" in f.mon.transitions[-1].reason
    assert f.mon.reset(f.t)[0]
    f.tick(100)
    assert f.mon.state == BridgeState.ENABLED


def test_command_timeout_is_not_a_fault():
    f = Feed().enabled()
    assert f.mon.command_fresh(f.t)
    assert not f.mon.command_fresh(f.t + f.cfg.timeouts.command + 1e-6)
    diags = f.mon.diagnostics(f.t + 0.06)
    assert any(d.name == "can_bridge/command" and d.level == Level.WARN and "valves neutral" in d.message
               for d in diags)
