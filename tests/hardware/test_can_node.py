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

import gc
import math
import os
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
#: Period of the stand-in controller's commands [s]: a fifth of the command timeout keeps them fresh, and
#: leaves this one Python thread time for the bridge's own 1 kHz updates and the bus monitor
COMMAND_PERIOD = 0.01
#: The bus monitor reads the bus every this [s]: a frame's time on the monitor is up to this late. The
#: harness's other work (taking the node's messages) runs at this period too, not every bridge period.
#: This process hosts the bridge under SCHED_FIFO, and the kernel gives real-time tasks at most
#: sched_rt_runtime_us = 950 000 µs of each 1 s per CPU (RT throttling; "sched: RT throttling activated" in
#: dmesg here): a process busy ~95 % of a CPU is then held for up to 50 ms each second — past the ECU's
#: 40 ms heartbeat timeout. The harness keeps this process at ~80 % (measured: 0.95 before, 0.80 after)
MONITOR_PERIOD = 0.002
#: The stand-in's executor (its command timer, service clients) is spun every this [s]: an rclpy
#: spin_once costs ~0.25 ms here; the commands still come every COMMAND_PERIOD to EXECUTOR_PERIOD later
EXECUTOR_PERIOD = COMMAND_PERIOD / 2
#: SCHED_FIFO priority of this process while it hosts the bridge node (the scenario's bridge_fifo)
BRIDGE_FIFO = 40


class BusMonitor:
    """A listening member of the loopback channel. ``poll`` only stores (monotonic receive time, raw frame);
    ``of(name)`` decodes that frame's entries when asked, once each: decoding every frame as it arrives
    doubled the decoding this process does beside the bridge's own, and pushed this SCHED_FIFO process
    towards the real-time throttling limit (see MONITOR_PERIOD)."""

    def __init__(self, channel, codec: FrameCodec):
        self.bus = LoopbackBus(channel)
        self.codec = codec
        self.frames: list = []          # (monotonic receive time, python-can Message)
        self._decoded: dict = {}        # name -> (frames scanned, [(time, values or None)])

    def poll(self) -> None:
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            self.frames.append((time.monotonic(), msg))

    def of(self, name):
        """[(receive time, values, or None for a frame that fails its checksum)] of frame ``name``."""
        frame_id = self.codec.frames[name].frame_id
        scanned, out = self._decoded.get(name, (0, []))
        for t, msg in self.frames[scanned:]:
            if msg.arbitration_id == frame_id and (f := self.codec.decode(msg)) is not None:
                out.append((t, f.values if f.crc_ok else None))
        self._decoded[name] = (len(self.frames), out)
        return list(out)

    def close(self):
        self.bus.shutdown()


class NodeRig:
    """The bridge node (its own polling loop) and a controller stand-in (an executor) in this thread, the ECU
    in its own process."""

    def __init__(self, tmp_path, monkeypatch, ecu_args=()):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from ehm.nodes.can_bridge import DIAGNOSTICS_TOPIC, CanBridgeNode
        from ehm.nodes.common import TOPICS, parameter_overrides, qos, valve_msg

        monkeypatch.setenv("EHM_CAN_LOOPBACK_DIR", str(tmp_path))
        # this process hosts the bridge node: under SCHED_FIFO as the bridge's own process is (from before
        # rclpy's middleware threads start, so that they inherit it); the normal scheduler where that is
        # not permitted (then a loaded machine may stall it past the ECU's 40 ms heartbeat timeout)
        self._policy = os.sched_getscheduler(0), os.sched_getparam(0)
        # the recordings of this harness (every frame, update and message) grow by thousands of objects a
        # second: a full garbage collection over them stalls the process for tens of milliseconds, past the
        # ECU's heartbeat timeout. Collected once now, then off while the rig runs (the bench does the same)
        gc.collect()
        gc.disable()
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(BRIDGE_FIFO))
        except OSError:
            pass
        self.channel = unique_channel("node")
        self.ecu = spawn_ecu(RIG_SCENARIO, self.channel, str(tmp_path), ["--fifo", "50", *ecu_args])
        self.t_ecu_ready = time.monotonic()
        mapping = deep_merge(load_yaml(resolve_path(OVER_CAN)),
                             {"duration": 120.0, "actuation": {"can": {"bus": {"channel": self.channel}}}})
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = CanBridgeNode(context=self.ctx,
                                  parameter_overrides=parameter_overrides(
                                      {"scenario": mapping, "node": {"authorised_publishers": ["controller_stand_in"]}}))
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

        self.driver.create_timer(COMMAND_PERIOD, command)
        self.diagnostics = []        # (monotonic, DiagnosticArray)
        self.states = []             # (monotonic, JointState)
        self.stalls = []
        # taken in batches every loop (an executor handing out one message per wake-up let the 1 kHz
        # states starve the diagnostics)
        self.received_diagnostics = []      # (monotonic, DiagnosticArray) as delivered to a subscriber
        self._taken = [(self.driver.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, lambda m: None, qos(100)),
                        self.received_diagnostics),
                       (self.driver.create_subscription(JointState, TOPICS["cylinder_states"], lambda m: None, qos()),
                        self.states)]
        # what the node publishes on /diagnostics, when it publishes it (the delivery to a subscriber of
        # this same busy process lags by up to seconds: the fault tests judge the node, not the middleware)
        publish = self.node.pub_diag.publish

        def recorded_publish(msg):
            self.diagnostics.append((time.monotonic(), msg))
            publish(msg)

        self.node.pub_diag.publish = recorded_publish
        self.ex = SingleThreadedExecutor(context=self.ctx)      # the stand-in's timer; the bridge polls itself
        self.ex.add_node(self.driver)

    def _drain(self):
        for sub, sink in self._taken:
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, False)) is not None:
                    sink.append((time.monotonic(), taken[0]))

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        next_poll = next_spin = 0.0
        while time.monotonic() < deadline:
            self.node.poll()                     # sleeps until the bridge's next period
            now = time.monotonic()
            if now >= next_poll:                 # the harness's own work, every MONITOR_PERIOD
                self._drain()
                self.monitor.poll()
                next_poll = now + MONITOR_PERIOD
            if now >= next_spin:                 # the stand-in's timer and service clients
                self.ex.spin_once(timeout_sec=0.0)
                next_spin = now + EXECUTOR_PERIOD
            if predicate():
                return True
        self.monitor.poll()
        self._drain()
        return False

    def hold_until(self, predicate, timeout):
        """Spin until ``predicate()``; a fault before it (a stall of this machine past a watchdog) is
        acknowledged with a reset and counted in ``self.stalls``. Returns the time the valves were last
        enabled before the predicate held."""
        def check():
            if predicate():
                return True
            if self.core.state == BridgeState.FAULT and self.core.reset(time.monotonic())[0]:
                self.stalls.append(self.core.safety.transitions[-2].reason)
            return False

        assert self.spin_until(check, timeout), f"not reached within {timeout} s; stalls {self.stalls}"
        return max(tr.time for tr in self.core.safety.transitions if tr.new == BridgeState.ENABLED)

    def call_reset(self):
        """Call the bridge's ~/reset service as a remote client does: (success, message)."""
        from std_srvs.srv import Trigger

        client = self.driver.create_client(Trigger, "/ehm/can_bridge/reset")
        try:
            assert self.spin_until(client.service_is_ready, 5.0), "no /ehm/can_bridge/reset service"
            future = client.call_async(Trigger.Request())
            assert self.spin_until(future.done, 5.0), "no answer from /ehm/can_bridge/reset"
            return future.result().success, future.result().message
        finally:
            self.driver.destroy_client(client)

    def spin(self, seconds):
        self.spin_until(lambda: False, seconds)

    def enable(self, attempts=5):
        """Valves live and moving out at U for 0.3 s. A fault before any injected one is a stall of this
        machine past a watchdog (the ECU's 40 ms heartbeat timeout: other sessions' load); it is
        acknowledged with a reset, as an operator would, and counted in ``self.stalls`` (at most
        ``attempts`` - 1 times)."""
        self.stalls = []
        for _ in range(attempts):
            assert self.spin_until(lambda: self.core.valves_live, 20.0), [str(d) for d in self.core.diagnostics()]
            self.spin(0.3)
            if self.core.valves_live:
                assert self.states
                return
            self.stalls.append(self.core.safety.fault_reason)
            self.spin_until(lambda: self.core.reset(time.monotonic())[0] and self.core.state != BridgeState.FAULT,
                            5.0)
        raise AssertionError(f"the bridge faulted {attempts} times before any injected fault: {self.stalls}")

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

        if getattr(self, "_closed", False):
            return
        self._closed = True
        try:
            self.node.close()
            self.ex.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
            self.driver.destroy_node()
        finally:
            rclpy.shutdown(context=self.ctx)
            os.sched_setscheduler(0, *self._policy)
            gc.enable()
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
    """After ``since`` the node keeps its updates going and, one diagnostics period later, still publishes
    its periodic /diagnostics (nothing crashed, nothing hangs)."""
    from ehm.nodes.can_bridge import DIAGNOSTICS_PERIOD

    rig.spin(DIAGNOSTICS_PERIOD + 0.1)
    ticks = [t for t, *_ in rig.updates if t > since]
    assert len(ticks) > 500 * DIAGNOSTICS_PERIOD and rig.updates[-1][0] > time.monotonic() - 0.1
    assert any(t > since + DIAGNOSTICS_PERIOD / 2 for t, _ in rig.diagnostics)   # the next periodic one


class Stalled(Exception):
    """The bridge faulted for a reason other than the injected fault (this machine stalled it)."""


def first_fault(rig, since, expected):
    """The first FAULT/BUS_OFF transition after ``since``; Stalled unless its reason starts with one of
    ``expected``."""
    tr = next((tr for tr in rig.core.safety.transitions if tr.time >= since
               and tr.new in (BridgeState.FAULT, BridgeState.BUS_OFF)), None)
    if tr is None or not tr.reason.startswith(expected):
        raise Stalled(f"fault {tr.reason if tr else None!r}, expected {expected}")
    return tr


def with_retries(node_rig, attempt, *ecu_args, tries=3):
    """``attempt(rig)`` on a fresh rig until it does not raise Stalled (at most ``tries``)."""
    stalls = []
    for _ in range(tries):
        rig = node_rig(*ecu_args)
        try:
            return attempt(rig)
        except Stalled as exc:
            stalls.append(str(exc))
            rig.close()
    pytest.fail(f"every attempt was stalled past a watchdog by this machine's load: {stalls}")


def no_fault_since(rig, since):
    """Stalled if the bridge faulted after ``since`` (in a test that injects none)."""
    tr = [tr for tr in rig.core.safety.transitions if tr.time >= since and tr.new == BridgeState.FAULT]
    if tr:
        raise Stalled(tr[0].reason)


def test_states_and_diagnostics_through_the_node(node_rig):
    def attempt(rig):
        rig.enable()
        t0 = time.monotonic()
        n0 = rig.node.n_published
        rig.spin(0.5)
        no_fault_since(rig, t0)
        # one state per 1 kHz period while the data is fresh (at least half of them on a loaded machine)
        assert rig.node.n_published - n0 > 250
        js = [m for t, m in rig.states if t >= t0]
        assert len(js) > 100
        x = np.array([m.position[0] for m in js])
        v = np.array([m.velocity[0] for m in js])
        assert list(js[-1].name) == ["cylinder"] and np.all(np.diff(x) >= -1e-6) and x[-1] - x[0] > 0.01
        assert np.all(v > 0)                                  # moving out at U
        stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in js])
        assert abs(stamps[-1] - time.time()) < 1.0 and np.all(np.diff(stamps) > 0)    # real-time stamps
        rig.spin(1.1)                                         # one periodic /diagnostics at least
        no_fault_since(rig, t0)
        last = rig.diagnostics[-1][1]
        names = {st.name: st for st in last.status}
        assert names["can_bridge/state"].message == "valves enabled" and names["can_bridge/state"].level == b"\x00"
        assert names["can_bridge/bus"].message == "bus open"
        assert "can_bridge/rx/Position_Cylinder" in names and "can_bridge/freshness/Position_Cylinder" in names
        assert names["can_bridge/states"].message == "publishing /ehm/cylinder_states"
        assert not rig.errors_after(t0)
        # and they reach a subscriber (in this busy process the delivery lags by up to seconds)
        assert rig.spin_until(lambda: rig.received_diagnostics, 5.0)
        assert any(st.name == "can_bridge/state" for st in rig.received_diagnostics[-1][1].status)

    with_retries(node_rig, attempt)


def test_command_timeout_gives_neutral(node_rig):
    def attempt(rig):
        rig.enable()
        t0 = time.monotonic()
        rig.commanding = False
        t_last = rig.last_command
        rig.spin(0.3)
        no_fault_since(rig, t0)
        dt = rig.neutral_after(t_last) - t_last
        # the bridge stops at timeouts.command after the last command it received; the command arrives
        # after it was published, so the latency from the publication is the timeout plus the delivery
        # (< 10 ms: one scheduling stall of this process)
        assert rig.core.config.timeouts.command - 0.002 <= dt <= rig.core.config.timeouts.command + 0.010
        assert rig.core.state == BridgeState.ENABLED and rig.core.neutral_sent()   # no fault: just no command
        warn = [st.message for st in rig.diagnostics[-1][1].status if st.name == "can_bridge/command"]
        assert warn and "no valid valve command" in warn[0]
        valve = rig.monitor.of("Valve_Cylinder")
        assert valve[-1][1]["Enable"] == 0 and valve[-1][1]["Direction"] == "NEUTRAL"
        assert_still_running(rig, t_last)

    with_retries(node_rig, attempt)


def test_rogue_valve_command_publisher_gives_neutral(node_rig):
    """Command authority over CAN: a second publisher on /ehm/valve_commands (not the wired controller)
    → the bridge takes no command (neither can be told apart), the command timeout puts the valves
    neutral, an ERROR names it on /diagnostics; once it is gone the controller's commands drive again.
    Margin: detection within the discovery of the rogue plus one check (20 periods), bounded by 5 s."""
    from ehm_msgs.msg import ValveCommand

    from ehm.nodes.common import TOPICS, qos, valve_msg

    def attempt(rig):
        import rclpy

        rig.enable()
        rogue = rclpy.create_node("rogue", context=rig.ctx)
        pub = rogue.create_publisher(ValveCommand, TOPICS["valve_commands"], qos())
        rogue.create_timer(COMMAND_PERIOD, lambda: pub.publish(valve_msg(0, ["cylinder"], [-U], "spool")))
        rig.ex.add_node(rogue)
        try:
            assert rig.spin_until(lambda: bool(rig.node.authority.rogues) and rig.core.neutral_sent(), 5.0), \
                "the rogue was not detected, or the valves did not go neutral"
            assert rig.node.authority.rogues == {TOPICS["valve_commands"]: ["/rogue"]}
            assert rig.spin_until(lambda: any(st.name == "can_bridge/authority" and "/rogue" in st.message
                                              for _, arr in rig.diagnostics[-3:] for st in arr.status), 3.0), \
                "no /diagnostics error naming the rogue"
        finally:
            rig.ex.remove_node(rogue)
            rogue.destroy_node()
        assert rig.spin_until(lambda: not rig.node.authority.rogues and not rig.core.neutral_sent(), 5.0), \
            "the controller's commands did not drive again after the rogue left"

    with_retries(node_rig, attempt)


def test_corrupted_frames_give_neutral_and_an_error(node_rig):
    def attempt(rig):
        rig.enable()
        t_enabled = rig.hold_until(lambda: any(v is None for _, v in rig.monitor.of("Position_Cylinder")), 10.0)
        rig.spin(0.3)
        tr = first_fault(rig, t_enabled, ("Position_Cylinder rejected: checksum",))
        # the first bad frame on the bus: read by the monitor up to a monitor period (more when this
        # process is slow) after it arrived, or by the bridge, whichever is earlier
        t_fault = min(next(t for t, v in rig.monitor.of("Position_Cylinder") if v is None) - MONITOR_PERIOD,
                      tr.time)
        dt = rig.neutral_after(t_fault) - t_fault
        assert dt <= rig.core.config.timeouts.command
        assert rig.core.state == BridgeState.FAULT
        errs = rig.errors_after(t_fault)
        assert any("Position_Cylinder rejected: checksum" in e for e in errs), errs
        assert any("can_bridge/state: FAULT, valves neutral" in e for e in errs), errs
        late = [v for t, v in rig.monitor.of("Valve_Cylinder") if t > t_fault + rig.core.config.timeouts.command]
        assert late and all(v["Enable"] == 0 and v["Direction"] == "NEUTRAL" for v in late)
        assert_still_running(rig, t_fault)
        # ~/reset (std_srvs/Trigger) while the frames are still corrupted: refused, naming the cause
        ok, msg = rig.call_reset()
        assert not ok and "fault still present" in msg and "Position_Cylinder" in msg, msg
        # after the fault (ECU time 6 s): good frames again, the reset accepted, the valves live again
        assert rig.spin_until(lambda: rig.monitor.of("Position_Cylinder")[-1][1] is not None, 5.0)
        rig.spin(rig.core.config.timeouts.sensor + 0.01)
        ok, msg = rig.call_reset()
        assert ok and msg == "fault reset", msg
        assert rig.spin_until(lambda: rig.core.valves_live, 1.0), rig.core.safety.transitions[-3:]

    with_retries(node_rig, attempt, "--fault", "corrupt_checksum:Position_Cylinder@4.0-6.0")


def test_stuck_sensor_gives_neutral_and_an_error(node_rig):
    def attempt(rig):
        rig.enable()
        t_enabled = rig.hold_until(lambda: rig.core.state == BridgeState.FAULT and "stuck" in rig.core.safety.fault_reason,
                                   10.0)
        rig.spin(0.3)
        first_fault(rig, t_enabled, ("cylinder position sensor stuck",))
        pos = [(t, v["Position"]) for t, v in rig.monitor.of("Position_Cylinder") if v is not None]
        # the last change dated on the bus (at most MONITOR_PERIOD after it was sent; later if this process
        # was held up: then earlier than the monitor says) bounds the latency from above; the bridge's own
        # receive time of it (what its window counts from) bounds it from below: never before the window
        t_fault = next(t for (t, p), (_, q) in zip(pos[::-1][1:], pos[::-1]) if p != q) - MONITOR_PERIOD
        t_seen = rig.core.decoder.values[(0, "position")].changed_at
        t_neutral = rig.neutral_after(t_fault)
        stuck_time = rig.core.config.safety.stuck_time
        assert t_neutral - t_seen >= stuck_time - 1e-9, (t_neutral, t_seen)
        assert t_neutral - t_fault <= stuck_time + rig.core.config.timeouts.command, (t_neutral, t_fault)
        assert any("position sensor stuck" in e for e in rig.errors_after(t_fault)), rig.errors_after(t_fault)
        assert rig.states[-1][0] > time.monotonic() - 0.1     # a stuck sensor is still data: states go on
        assert_still_running(rig, t_fault)

    with_retries(node_rig, attempt, "--fault", "stuck:cylinder.position@4.0")


def test_killed_ecu_gives_neutral_and_an_error(node_rig):
    def attempt(rig):
        rig.enable()
        t_enabled = time.monotonic()
        rig.ecu.kill()
        t_fault = time.monotonic()
        rig.spin(0.4)
        first_fault(rig, t_enabled, ("Position_Cylinder late", "Pressure_Cylinder late", "ECU_Status late"))
        dt = rig.neutral_after(t_fault) - t_fault
        assert dt <= rig.core.config.timeouts.command
        errs = rig.errors_after(t_fault)
        assert any("late" in e for e in errs) and any("no usable sensor data" in e for e in errs), errs
        assert rig.states[-1][0] < t_fault + rig.core.config.timeouts.sensor + 0.01   # no stale states as new
        assert_still_running(rig, t_fault)

    with_retries(node_rig, attempt)


def test_bus_closed_under_the_bridge(node_rig):
    def attempt(rig):
        rig.enable()
        t_enabled = time.monotonic()
        rig.core.link.bus.shutdown()          # the bridge's socket closes under it
        t_fault = time.monotonic()
        hb = rig.monitor.of("Bridge_Heartbeat")
        rig.spin(0.8)                         # longer than timeouts.reconnect (0.5 s)
        first_fault(rig, t_enabled, ("bus closed",))
        cfg = rig.core.config
        # no frame can leave a closed bus: the ECU's watchdog puts the valves neutral at timeouts.heartbeat
        # (40 ms < one command timeout) after the last heartbeat, and reports it in its next status frame
        # (cycle 10 ms), read by the monitor up to one monitor period later; 3 ms for the ECU's own 1 ms period
        t_hb = max(t for t, _ in hb)
        assert not [t for t, _ in rig.monitor.of("Bridge_Heartbeat") if t_fault + MONITOR_PERIOD < t < t_fault + 0.4]
        status = [(t, v["State"]) for t, v in rig.monitor.of("ECU_Status") if t > t_hb and v is not None]
        t_lost, state = next((t, s) for t, s in status if s != "ACTIVE")
        assert state == "HEARTBEAT_LOST"
        assert t_lost - t_hb <= cfg.timeouts.heartbeat + 0.010 + MONITOR_PERIOD + 0.003
        assert any(st == BridgeState.BUS_OFF for t, _, _, st in rig.updates if t_fault <= t <= t_fault + 0.01)
        assert any("bus closed" in e for e in rig.errors_after(t_fault)), rig.errors_after(t_fault)
        # reconnected after timeouts.reconnect: latched fault, neutral frames on the bus again
        assert rig.core.link.reconnects == 1 and rig.core.state == BridgeState.FAULT and rig.core.neutral_sent()
        back = [v for t, v in rig.monitor.of("Valve_Cylinder") if t > t_fault + MONITOR_PERIOD]
        assert back and all(v["Enable"] == 0 for v in back)
        assert any("latched" in e for e in rig.errors_after(t_fault + cfg.timeouts.reconnect))
        assert_still_running(rig, t_fault)

    with_retries(node_rig, attempt)
