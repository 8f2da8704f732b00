"""The CAN bridge node (ehm.nodes.can_bridge) against the simulated ECU in its own process, on the loopback
bus, on the wall clock: faults through the node end in neutral valves within one command timeout and an
ERROR on /diagnostics, and the node keeps running.

The test process plays the controller (ValveCommand at 1 kHz, open loop) and watches the bus with a
member of its own (:class:`BusMonitor`: every frame with its receive time), which also dates each fault's
onset on the bus — the first corrupted frame, the last position change of a stuck sensor — so that the
measured latencies are never shorter than the real ones. The bridge's own updates are recorded by wrapping
``CanBridge.update`` (time, valves live, neutral frames sent).

Margins: the detection latencies are set by the mapping (config/machine/single_cylinder.yaml can:): a
corrupted frame — its own update (1 ms); the ECU killed — timeouts.sensor (20 ms); a stuck position —
safety.stuck_time (0.1 s, the detection window by definition) after its last change; no command —
timeouts.command (50 ms). What remains of one command timeout (50 ms) on top is the margin for this
process's scheduling on a loaded machine. Marked ``realtime`` and ``serial`` (timing phase only).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from ehm.config import load_yaml
from ehm.hardware.bench import spawn_ecu
from ehm.hardware.codec import FrameCodec
from ehm.hardware.diagnostics import Level
from ehm.hardware.loopback import LoopbackBus
from ehm.hardware.safety import BridgeState
from ehm.sim.scenario import deep_merge, resolve_path
from conftest import RIG_SCENARIO, unique_channel

pytestmark = [pytest.mark.realtime, pytest.mark.serial, pytest.mark.ros]
OVER_CAN = "config/scenarios/case1_over_can.yaml"
U = 0.1


class BusMonitor:
    """A listening member of the loopback channel: (monotonic receive time, frame name, values or None
    for a frame that fails its checksum)."""

    def __init__(self, channel, codec: FrameCodec):
        self.bus = LoopbackBus(channel)
        self.codec = codec
        self.frames: list = []

    def poll(self) -> None:
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            f = self.codec.decode(msg)
            if f is not None:
                self.frames.append((time.monotonic(), f.name, f.values if f.crc_ok else None))

    def of(self, name):
        return [(t, v) for t, n, v in self.frames if n == name]

    def close(self):
        self.bus.shutdown()


class NodeRig:
    """The bridge node and a controller stand-in in one executor, the ECU in its own process."""

    def __init__(self, tmp_path, monkeypatch, ecu_args=()):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from ehm.nodes.can_bridge import DIAGNOSTICS_TOPIC, CanBridgeNode
        from ehm.nodes.common import TOPICS, parameter_overrides, qos, valve_msg

        monkeypatch.setenv("EHM_CAN_LOOPBACK_DIR", str(tmp_path))
        self.channel = unique_channel("node")
        self.ecu = spawn_ecu(RIG_SCENARIO, self.channel, str(tmp_path), ["--fifo", "50", *ecu_args])
        self.t_ecu_ready = time.monotonic()
        mapping = deep_merge(load_yaml(resolve_path(OVER_CAN)),
                             {"duration": 120.0, "actuation": {"can": {"bus": {"channel": self.channel}}}})
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = CanBridgeNode(context=self.ctx,
                                  parameter_overrides=parameter_overrides({"scenario": mapping, "node": {}}))
        self.core = self.node.core
        self.monitor = BusMonitor(self.channel, self.core.codec)
        self.updates = []            # (now, valves live, neutral sent, state)
        update = self.core.update

        def recorded(now):
            st = update(now)
            self.updates.append((now, st.valves_live, self.core.neutral_sent(), st.state))
            return st

        self.core.update = recorded
        self.driver = rclpy.create_node("controller_stand_in", context=self.ctx)
        from diagnostic_msgs.msg import DiagnosticArray
        from ehm_msgs.msg import ValveCommand
        from sensor_msgs.msg import JointState

        pub = self.driver.create_publisher(ValveCommand, TOPICS["valve_commands"], qos())
        self.commanding = True
        self.last_command = -math.inf

        def command():
            if self.commanding:
                pub.publish(valve_msg(0, ["cylinder"], [U], "spool"))
                self.last_command = time.monotonic()

        self.driver.create_timer(0.001, command)
        self.diagnostics = []        # (monotonic, DiagnosticArray)
        self.states = []             # (monotonic, JointState)
        self.driver.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                        lambda m: self.diagnostics.append((time.monotonic(), m)), qos(100))
        self.driver.create_subscription(JointState, TOPICS["cylinder_states"],
                                        lambda m: self.states.append((time.monotonic(), m)), qos())
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.driver)

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        next_poll = 0.0
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.001)
            now = time.monotonic()
            if now >= next_poll:
                self.monitor.poll()
                next_poll = now + 0.002
            if predicate():
                return True
        self.monitor.poll()
        return False

    def spin(self, seconds):
        self.spin_until(lambda: False, seconds)

    def enable(self):
        assert self.spin_until(lambda: self.core.valves_live, 20.0), [str(d) for d in self.core.diagnostics()]
        self.spin(0.3)                                   # moving out at U
        assert self.core.valves_live and self.states

    def neutral_after(self, t_fault):
        """First update at or after ``t_fault`` with the valves not live and neutral frames sent."""
        return next((t for t, live, neutral, _ in self.updates if t >= t_fault and not live and neutral), None)

    def errors_after(self, t):
        out = []
        for tr, arr in self.diagnostics:
            if tr >= t:
                out += [f"{s.name}: {s.message}" for s in arr.status if s.level == bytes([Level.ERROR])]
        return out

    def close(self):
        import rclpy

        try:
            self.node.close()
            self.ex.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
            self.driver.destroy_node()
        finally:
            rclpy.shutdown(context=self.ctx)
            self.monitor.close()
            if self.ecu.poll() is None:
                self.ecu.kill()
            self.ecu.communicate(timeout=30)


@pytest.fixture
def node_rig(tmp_path, monkeypatch):
    rigs = []

    def make(*ecu_args):
        r = NodeRig(tmp_path, monkeypatch, ecu_args)
        rigs.append(r)
        return r

    yield make
    for r in rigs:
        r.close()


def assert_still_running(rig, since):
    """The node kept its 1 kHz updates and its diagnostics going after ``since`` (nothing crashed)."""
    ticks = [t for t, *_ in rig.updates if t > since]
    assert len(ticks) > 100 and rig.updates[-1][0] > time.monotonic() - 0.1
    assert any(t > since + 0.2 for t, _ in rig.diagnostics)


def test_states_and_diagnostics_through_the_node(node_rig):
    rig = node_rig()
    rig.enable()
    t0 = time.monotonic()
    rig.spin(0.5)
    js = [m for t, m in rig.states if t >= t0]
    # one state per 1 kHz period while the data is fresh (at least half of them on a loaded machine)
    assert len(js) > 250
    x = np.array([m.position[0] for m in js])
    v = np.array([m.velocity[0] for m in js])
    assert list(js[-1].name) == ["cylinder"] and np.all(np.diff(x) >= -1e-6) and x[-1] - x[0] > 0.01
    assert np.all(v > 0)                                  # moving out at U
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in js])
    assert abs(stamps[-1] - time.time()) < 1.0 and np.all(np.diff(stamps) > 0)    # real-time stamps
    last = rig.diagnostics[-1][1]
    names = {s.name: s for s in last.status}
    assert names["can_bridge/state"].message == "valves enabled" and names["can_bridge/state"].level == b"\x00"
    assert names["can_bridge/bus"].message == "bus open"
    assert "can_bridge/rx/Position_Cylinder" in names and "can_bridge/freshness/Position_Cylinder" in names
    assert not rig.errors_after(t0)


def test_command_timeout_gives_neutral(node_rig):
    rig = node_rig()
    rig.enable()
    rig.commanding = False
    t_last = rig.last_command
    rig.spin(0.3)
    dt = rig.neutral_after(t_last) - t_last
    # the bridge stops at timeouts.command after the last command it received; the command arrives after
    # it was published, so the latency from the publication is the timeout plus the delivery (< 10 ms:
    # one scheduling stall of this process)
    assert rig.core.config.timeouts.command - 0.002 <= dt <= rig.core.config.timeouts.command + 0.010
    assert rig.core.state == BridgeState.ENABLED and rig.core.neutral_sent()   # no fault: just no command
    warn = [s.message for s in rig.diagnostics[-1][1].status if s.name == "can_bridge/command"]
    assert warn and "no valid valve command" in warn[0]
    valve = rig.monitor.of("Valve_Cylinder")
    assert valve[-1][1]["Enable"] == 0 and valve[-1][1]["Direction"] == "NEUTRAL"
    assert_still_running(rig, t_last)


def test_corrupted_frames_give_neutral_and_an_error(node_rig):
    rig = node_rig("--fault", "corrupt_checksum:Position_Cylinder@4.0")
    rig.enable()
    assert rig.spin_until(lambda: any(v is None for _, v in rig.monitor.of("Position_Cylinder")), 10.0)
    rig.spin(0.3)
    t_fault = next(t for t, v in rig.monitor.of("Position_Cylinder") if v is None)   # first bad frame seen
    dt = rig.neutral_after(t_fault - 0.002) - t_fault
    assert dt <= rig.core.config.timeouts.command
    assert rig.core.state == BridgeState.FAULT
    assert any("Position_Cylinder rejected: checksum" in e for e in rig.errors_after(t_fault)), rig.errors_after(t_fault)
    assert any("can_bridge/state: FAULT, valves neutral" in e for e in rig.errors_after(t_fault))
    late = [v for t, v in rig.monitor.of("Valve_Cylinder") if t > t_fault + rig.core.config.timeouts.command]
    assert late and all(v["Enable"] == 0 and v["Direction"] == "NEUTRAL" for v in late)
    assert_still_running(rig, t_fault)


def test_stuck_sensor_gives_neutral_and_an_error(node_rig):
    rig = node_rig("--fault", "stuck:cylinder.position@4.0")
    rig.enable()
    assert rig.spin_until(lambda: rig.core.state == BridgeState.FAULT, 10.0)
    rig.spin(0.3)
    pos = [(t, v["Position"]) for t, v in rig.monitor.of("Position_Cylinder") if v is not None]
    t_fault = next(t for (t, p), (_, q) in zip(pos[::-1][1:], pos[::-1]) if p != q)   # the last change
    dt = rig.neutral_after(t_fault) - t_fault
    stuck_time = rig.core.config.safety.stuck_time
    assert stuck_time - 0.005 <= dt <= stuck_time + rig.core.config.timeouts.command
    assert any("position sensor stuck" in e for e in rig.errors_after(t_fault)), rig.errors_after(t_fault)
    assert rig.states[-1][0] > time.monotonic() - 0.1     # a stuck sensor is still data: states go on
    assert_still_running(rig, t_fault)


def test_killed_ecu_gives_neutral_and_an_error(node_rig):
    rig = node_rig()
    rig.enable()
    rig.ecu.kill()
    t_fault = time.monotonic()
    rig.spin(0.4)
    dt = rig.neutral_after(t_fault) - t_fault
    assert dt <= rig.core.config.timeouts.command
    errs = rig.errors_after(t_fault)
    assert any("late" in e for e in errs) and any("no usable sensor data" in e for e in errs), errs
    assert rig.states[-1][0] < t_fault + rig.core.config.timeouts.sensor + 0.01   # no stale states as new
    assert_still_running(rig, t_fault)


def test_bus_closed_under_the_bridge(node_rig):
    rig = node_rig()
    rig.enable()
    rig.core.link.bus.shutdown()          # the bridge's socket closes under it
    t_fault = time.monotonic()
    hb = rig.monitor.of("Bridge_Heartbeat")
    rig.spin(0.8)                         # longer than timeouts.reconnect (0.5 s)
    cfg = rig.core.config
    # no frame can leave a closed bus: the ECU's watchdog puts the valves neutral at timeouts.heartbeat
    # (40 ms < one command timeout) after the last heartbeat, and reports it in its next status frame
    # (cycle 10 ms)
    t_hb = max(t for t, _ in hb)
    assert not [t for t, _ in rig.monitor.of("Bridge_Heartbeat") if t_fault + 0.002 < t < t_fault + 0.4]
    status = [(t, v["State"]) for t, v in rig.monitor.of("ECU_Status") if t > t_hb and v is not None]
    t_lost = next(t for t, s in status if s != "ACTIVE")
    assert next(s for t, s in status if s != "ACTIVE") == "HEARTBEAT_LOST"
    assert t_lost - t_hb <= cfg.timeouts.heartbeat + 0.010 + 0.005
    assert any(st == BridgeState.BUS_OFF for t, _, _, st in rig.updates if t_fault <= t <= t_fault + 0.01)
    assert any("bus closed" in e for e in rig.errors_after(t_fault)), rig.errors_after(t_fault)
    # reconnected after timeouts.reconnect: latched fault, neutral frames on the bus again
    assert rig.core.link.reconnects == 1 and rig.core.state == BridgeState.FAULT and rig.core.neutral_sent()
    back = [v for t, v in rig.monitor.of("Valve_Cylinder") if t > t_fault + 0.002]
    assert back and all(v["Enable"] == 0 for v in back)
    assert any("latched" in e for e in rig.errors_after(t_fault + cfg.timeouts.reconnect))
    assert_still_running(rig, t_fault)
