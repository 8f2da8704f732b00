"""Safety inputs of the layer nodes (ehm.nodes.safety), end to end on real nodes in-process: the latched
e-stop (a node that starts while it is engaged comes up stopped), command authority (a rogue publisher on
/ehm/valve_commands is detected, reported on /diagnostics, ignored, the valves neutral while it persists)
in lockstep and in real time, the operator heartbeat in real time, and every node's /diagnostics status.

Oracles: with the valves neutral the cylinder is hydraulically locked, so |ẋ| decays below 2 mm/s within
0.2 s (as in the e-stop test); the rogue's spool −0.6 would drive the rod at ≈ 0.1–0.2 m/s toward its end
stop. Real-time tests state their wall-clock margins and carry the ``timing`` marker.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import rclpy

from ehm.nodes.common import TOPICS, make_executor, qos, time_to_ns
from ehm.nodes.inprocess import build_graph, graph_executor
from ehm.nodes.qos import latched_qos
from ehm.sim.scenario import deep_merge, load_scenario_mapping
from ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
LOCKED_SPEED = 2e-3        # [m/s] |ẋ| of a hydraulically locked rod 0.2 s after the valves went neutral
LOCK_STATES = 200          # states of 1 ms (≥ 0.2 s of plant time) after the stop before the rod is locked
ROGUE_SPOOL = -0.6         # the rogue's spool command (drives the rod toward its retracted end stop)


def _case1(duration: float, **patch) -> dict:
    m = load_scenario_mapping(SCEN / "case1_constrained.yaml")
    m = {k: v for k, v in m.items() if k != "variants"}
    return deep_merge(m, {"duration": duration, **patch})


class Probe:
    """Driver node: the e-stop (latched), a heartbeat, a recorder of states, valve commands, diagnostics."""

    def __init__(self, ctx, name="safety_probe"):
        from diagnostic_msgs.msg import DiagnosticArray
        from ehm_msgs.msg import ValveCommand
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Header

        self.node = rclpy.create_node(name, context=ctx)
        self.estop = self.node.create_publisher(Bool, TOPICS["estop"], latched_qos())
        self.heartbeat = self.node.create_publisher(Header, TOPICS["heartbeat"], qos(10))
        self.x: list[tuple[int, float, float, float]] = []       # (stamp ns, x, ẋ, wall time)
        self.u: list[tuple[int, float]] = []
        self.diag: list = []
        self.node.create_subscription(JointState, TOPICS["cylinder_states"], lambda m: self.x.append(
            (time_to_ns(m.header.stamp), m.position[0], m.velocity[0], time.monotonic())), qos())
        self.node.create_subscription(ValveCommand, TOPICS["valve_commands"], lambda m: self.u.append(
            (time_to_ns(m.header.stamp), m.command[0])), qos())
        self.node.create_subscription(DiagnosticArray, TOPICS["diagnostics"],
                                      lambda m: self.diag.extend(m.status), qos(100))

    def beat(self, source: str) -> None:
        from std_msgs.msg import Header

        self.heartbeat.publish(Header(frame_id=source))

    def statuses(self, layer: str) -> list:
        return [s for s in self.diag if s.name.startswith(f"ehm/{layer}:")]


class Rogue:
    """A node that publishes spool commands on /ehm/valve_commands, stamped with the latest state's stamp."""

    def __init__(self, ctx, names):
        from ehm_msgs.msg import ValveCommand

        from ehm.nodes.convert import valve_msg

        self.node = rclpy.create_node("rogue", context=ctx)
        self.pub = self.node.create_publisher(ValveCommand, TOPICS["valve_commands"], qos())
        self._msg = lambda ns: valve_msg(ns, names, np.full(len(names), ROGUE_SPOOL), "spool")

    def send(self, ns: int) -> None:
        self.pub.publish(self._msg(ns))


def _levels(statuses) -> set[int]:
    return {int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level) for s in statuses}


def test_a_node_started_during_an_active_estop_comes_up_stopped():
    """The e-stop is latched (transient local): a controller created after the e-stop was engaged — and
    after its publisher sent it — receives it and is stopped without any new message."""
    from ehm.nodes.controller import ControllerNode
    from ehm.nodes.params import parameter_overrides
    from std_msgs.msg import Bool

    with ros_context() as ctx:
        probe = Probe(ctx)
        probe.estop.publish(Bool(data=True))
        ex = make_executor("single", context=ctx)
        ex.add_node(probe.node)
        spin_until(ex, lambda: False, 0.3)
        node = ControllerNode(context=ctx, parameter_overrides=parameter_overrides({"scenario": _case1(1.0)}))
        ex.add_node(node)
        try:
            assert spin_until(ex, lambda: node.estop, 5.0), "the late controller did not receive the latched e-stop"
            assert node.safety.stops.held() == {"estop": "operator e-stop"}
            assert spin_until(ex, lambda: 1 in _levels(probe.statuses("controller")), 3.0), \
                "no WARN status of the stopped controller on /diagnostics"
            probe.estop.publish(Bool(data=False))
            assert spin_until(ex, lambda: not node.estop, 5.0)
        finally:
            ex.shutdown()
            node.destroy_node()
            probe.node.destroy_node()


def test_a_graph_started_during_an_active_estop_never_moves(tmp_path):
    """Lockstep case 1 started with the e-stop already engaged: every valve command is neutral and the rod
    stays where it started (the plan of case 1 moves it by 0.2 m/s within the first second). The
    controller's and the recorder's /diagnostics say so."""
    from std_msgs.msg import Bool

    with ros_context() as ctx:
        probe = Probe(ctx)
        probe.estop.publish(Bool(data=True))
        nodes = build_graph(_case1(1.0), tmp_path / "bag", context=ctx)
        ex = make_executor(graph_executor(nodes), context=ctx)
        for n in [*nodes.values(), probe.node]:
            ex.add_node(n)
        try:
            assert spin_until(ex, lambda: nodes["actuation"].done, 120.0), "the run did not complete"
        finally:
            ex.shutdown()
            for n in [*nodes.values(), probe.node]:
                n.destroy_node()
    assert len(probe.u) >= 900 and all(u == 0.0 for _, u in probe.u), "a valve opened during the e-stop"
    xs = np.array([x for _, x, _, _ in probe.x])
    assert np.ptp(xs) < 1e-6, f"the rod moved by {np.ptp(xs)} m"
    last = {kv.key: kv.value for kv in probe.statuses("controller")[-1].values}
    assert last["stop_reasons"] == "estop" and int(last["neutral_ticks.e-stop"]) > 0, last
    rec = [s for s in probe.diag if s.name.startswith("ehm/recorder:")]
    assert rec and _levels(rec) == {0}, "no OK recorder status"
    assert int({kv.key: kv.value for kv in rec[-1].values}["messages"]) > 0


def _run_with_rogue(mapping: dict, appear_s: float, leave_s: float, timeout: float):
    """Run ``mapping`` in-process; a rogue publishes on /ehm/valve_commands from sim time ``appear_s`` to
    ``leave_s`` (since the first state) with every state's stamp. Returns (probe, per-state (stamp, stopped), rogue's names)."""
    with ros_context() as ctx:
        probe = Probe(ctx)
        nodes = build_graph(mapping, None, context=ctx)
        act = nodes["actuation"]
        ex = make_executor(graph_executor(nodes), context=ctx)
        for n in [*nodes.values(), probe.node]:
            ex.add_node(n)
        rogue, gone, stopped, seen, last_ns = None, False, [], set(), -1
        t_end = time.monotonic() + timeout
        try:
            while not act.done and time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.01)
                if not probe.x:
                    continue
                ns = probe.x[-1][0] - probe.x[0][0]   # since the first state (real time: wall-clock stamps)
                if ns == last_ns:
                    continue
                last_ns = ns
                stopped.append((ns, act.estop))
                if rogue is None and not gone and appear_s * 1e9 <= ns < leave_s * 1e9:
                    rogue = Rogue(ctx, act.names)
                    ex.add_node(rogue.node)
                if rogue is not None:
                    rogue.send(probe.x[-1][0])
                    seen.update(n for r in act.safety.rogues.values() for n in r)
                    n_stopped = sum(1 for _, st in stopped if st)
                    if ns >= leave_s * 1e9 and n_stopped >= LOCK_STATES + 100:   # stopped long enough to judge
                        ex.remove_node(rogue.node)
                        rogue.node.destroy_node()
                        rogue, gone = None, True
            assert act.done, "the run did not complete"
        finally:
            ex.shutdown()
            for n in [*nodes.values(), probe.node]:
                n.destroy_node()
    return probe, stopped, seen


def _check_rogue_run(probe, stopped, seen, appear_s, leave_s):
    assert seen == {"/rogue"}, f"rogue publishers reported: {seen}"
    k_on = next(ns for ns, s in stopped if s)
    k_off = next((ns for ns, s in stopped if ns > k_on and not s), None)
    changes = [(ns, s) for (ns, s), (_, p) in zip(stopped[1:], stopped) if s != p]
    assert appear_s * 1e9 <= k_on, "stopped before the rogue appeared"
    assert k_off is not None and k_off >= leave_s * 1e9, \
        f"the stop did not last until the rogue left, or never ended: changes {changes}"
    # while it persists: hydraulically locked, the rogue's −0.6 ignored
    # 0.2 s of plant time after the stop: 200 states (real time publishes one state per timer callback,
    # which steps one or more periods; a loaded machine stretches wall time, never the plant's)
    t0 = probe.x[0][0]
    during = [v for ns, _, v, _ in probe.x if k_on <= ns - t0 < k_off]
    locked = [abs(v) for v in during[LOCK_STATES:]]
    assert locked and max(locked) < LOCKED_SPEED, f"the rod moved at {max(locked, default=None)} m/s with a rogue on the topic ({len(during)} states stopped)"
    errors = [s for s in probe.statuses("actuation") if "authority" in s.message]
    assert errors and 2 in _levels(errors) and "/rogue" in errors[0].message, "no ERROR naming the rogue"
    assert 0 in _levels(probe.statuses("actuation")), "no OK status of the actuation node"
    for layer in ("command", "planner", "controller", "actuation"):
        assert probe.statuses(layer), f"no /diagnostics status of the {layer} node"


def test_a_rogue_valve_command_publisher_is_ignored_in_lockstep():
    """Lockstep case 1: a rogue on /ehm/valve_commands from t = 1 s to 2.5 s (sim) stops the actuation
    node (valves neutral) until it is gone, reported on /diagnostics with its name; the run then goes on."""
    appear, leave = 1.0, 2.5
    probe, stopped, seen = _run_with_rogue(_case1(3.5), appear, leave, timeout=120.0)
    _check_rogue_run(probe, stopped, seen, appear, leave)


@pytest.mark.timing          # a real-time graph on the wall clock
def test_a_rogue_valve_command_publisher_is_ignored_in_real_time():
    """Real-time case 1 (PID, one process): as in lockstep. Detection takes the discovery of the rogue plus one authority check
    (50 ms); the check of the locked rod starts 0.2 s after the stop was detected."""
    appear, leave = 1.5, 3.5
    mapping = _case1(5.0, mode="realtime", controller={"kind": "pid"})   # PID: no /ehm/hydraulics at 1 kHz,
    probe, stopped, seen = _run_with_rogue(mapping, appear, leave, timeout=60.0)   # a lighter process
    _check_rogue_run(probe, stopped, seen, appear, leave)


@pytest.mark.timing          # a real-time graph on the wall clock
def test_missing_operator_heartbeat_stops_the_machine_in_real_time():
    """Real-time case 1 (PID, one process) with operator.heartbeat_timeout 0.3 s: nothing moves before the first heartbeat;
    heartbeats at 20 Hz let it run; 0.6 s without one stop every node (valves neutral, ERROR on
    /diagnostics), and it runs again once they come back. Margin: the stop must hold from 0.3 s + one
    check (20 ms) + 0.1 s of scheduling slack after the last beat."""
    source, timeout = "hb_source", 0.3
    mapping = _case1(6.0, mode="realtime", operator={"heartbeat_timeout": timeout, "heartbeat_source": source},
                     controller={"kind": "pid"})   # PID: no /ehm/hydraulics at 1 kHz, a lighter process
    with ros_context() as ctx:
        probe = Probe(ctx)
        nodes = build_graph(mapping, None, context=ctx)
        ex = make_executor(graph_executor(nodes), context=ctx)
        for n in [*nodes.values(), probe.node]:
            ex.add_node(n)
        layers = ("command", "planner", "controller", "actuation")
        try:
            assert spin_until(ex, lambda: len(probe.x) > 100, 20.0), "no states"
            assert all(nodes[n].estop for n in layers), "running before the first heartbeat"
            assert all(nodes[n].safety.stops.held().keys() == {"heartbeat"} for n in layers)

            def beat_for(seconds):
                end, last = time.monotonic() + seconds, 0.0
                while time.monotonic() < end:
                    if time.monotonic() - last >= 0.05:
                        probe.beat(source)
                        last = time.monotonic()
                    ex.spin_once(timeout_sec=0.005)

            beat_for(1.5)
            assert not any(nodes[n].estop for n in layers), "still stopped with heartbeats at 20 Hz"
            t_last = time.monotonic()
            # the states stepped after the latest the stop must hold, by their stamps (real time: the wall
            # clock when the state was published; the time it reaches this probe can lag behind under load)
            stop_from_ns = time.time_ns() + int((timeout + 0.02 + 0.1) * 1e9)

            def tail():     # from LOCK_STATES after that on
                after = [v for ns, _, v, _ in probe.x if ns > stop_from_ns]
                return after[LOCK_STATES:]

            spin_until(ex, lambda: len(tail()) >= 100, 10.0)   # no heartbeat: ≥ 0.8 s of wall time
            assert all(nodes[n].estop for n in layers), "not stopped without heartbeats"
            x_tail = tail()
            n_u = len(probe.u)
            beat_for(1.0)
            assert not any(nodes[n].estop for n in layers), "not running again after the heartbeats came back"
            end = time.monotonic() + 10.0                        # the valves open again within 10 s
            while time.monotonic() < end and not any(u != 0.0 for _, u in probe.u[n_u:]):
                beat_for(0.1)
        finally:
            ex.shutdown()
            for n in [*nodes.values(), probe.node]:
                n.destroy_node()
    assert x_tail and max(abs(v) for v in x_tail) < LOCKED_SPEED, "the rod moved without a heartbeat"
    assert any(u != 0.0 for _, u in probe.u[n_u:]), "the valves never opened again"
    errors = [s for s in probe.statuses("controller") if "heartbeat" in s.message]
    assert errors and 2 in _levels(errors), "no ERROR status naming the missing heartbeat"
