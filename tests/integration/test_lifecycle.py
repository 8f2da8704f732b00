"""Lifecycle of the managed nodes (controller, actuation: ehm.nodes.managed), through their lifecycle services.

Oracles: not active ⇒ the layer is stopped like an e-stop. With the valves neutral the cylinder is
hydraulically locked, so |ẋ| is below 2 mm/s 0.2 s after the stop (as in the e-stop and safety tests); in
case 1 the rod moves at ≈ 0.2 m/s during each stroke, so a reactivated node moves it again well above that.
An actuation node that is not active never starts the run (lockstep or real time): no state is published.
Real-time tests state their wall-clock margins and carry the ``timing`` marker.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import rclpy

from ehm.nodes.common import TOPICS, make_executor, qos, time_to_ns
from ehm.nodes.inprocess import build_graph, graph_executor
from ehm.sim.scenario import deep_merge, load_scenario_mapping
from ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
LOCKED_SPEED = 2e-3        # [m/s] |ẋ| of a hydraulically locked rod 0.2 s after the valves went neutral
LOCK_TIME = 0.2            # [s] from the stop until the rod is locked (and scheduling slack in real time)
MOVING_SPEED = 0.05        # [m/s] |ẋ| that counts as moving (a case-1 stroke runs at ≈ 0.2 m/s)


def _case1(duration: float, **patch) -> dict:
    m = load_scenario_mapping(SCEN / "case1_constrained.yaml")
    m = {k: v for k, v in m.items() if k != "variants"}
    return deep_merge(m, {"duration": duration, **patch})


class Probe:
    """A lifecycle client of the managed nodes and a recorder of states and valve commands."""

    def __init__(self, ctx, ns: str = "/ehm"):
        from ehm_msgs.msg import ValveCommand
        from lifecycle_msgs.srv import ChangeState, GetState
        from sensor_msgs.msg import JointState

        self.node = rclpy.create_node("lifecycle_probe", context=ctx)
        self.x: list[tuple[int, float, float]] = []     # (stamp ns, x, ẋ)
        self.u: list[tuple[int, float]] = []            # (stamp ns, spool command)
        # (arrival ns, ẋ) and (arrival ns, command): a window that ends when a transition is requested is
        # judged by arrival — whatever arrived before the request was computed before it; a message's stamp
        # is the state it answers, which a lagging actuation node dates earlier than the wall clock
        self.x_rx: list[tuple[int, float]] = []
        self.u_rx: list[tuple[int, float]] = []

        def on_state(m):
            self.x.append((time_to_ns(m.header.stamp), m.position[0], m.velocity[0]))
            self.x_rx.append((time.time_ns(), m.velocity[0]))

        def on_command(m):
            self.u.append((time_to_ns(m.header.stamp), m.command[0]))
            self.u_rx.append((time.time_ns(), m.command[0]))

        self.node.create_subscription(JointState, TOPICS["cylinder_states"], on_state, qos())
        self.node.create_subscription(ValveCommand, TOPICS["valve_commands"], on_command, qos())
        self.change = {n: self.node.create_client(ChangeState, f"{ns}/{n}/change_state") for n in ("controller", "actuation")}
        self.get = {n: self.node.create_client(GetState, f"{ns}/{n}/get_state") for n in ("controller", "actuation")}

    def transition(self, ex, node: str, label: str, timeout: float = 5.0) -> bool:
        """Call transition ``label`` of ``node`` through its change_state service; its success."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        assert spin_until(ex, self.change[node].service_is_ready, timeout), f"no {node}/change_state service"
        fut = self.change[node].call_async(ChangeState.Request(transition=Transition(label=label)))
        assert spin_until(ex, fut.done, timeout), f"{node}: no answer to {label}"
        return bool(fut.result().success)

    def state(self, ex, node: str) -> str:
        from lifecycle_msgs.srv import GetState

        assert spin_until(ex, self.get[node].service_is_ready, 5.0)
        fut = self.get[node].call_async(GetState.Request())
        assert spin_until(ex, fut.done, 5.0)
        return fut.result().current_state.label


def _spin_graph(nodes, probe):
    # real time in one process needs the events executor (graph_executor): on the single-threaded one this
    # graph stepped ~670 of 1000 periods/s and the probe received the states ~1.7 s late
    ex = make_executor(graph_executor(nodes), context=probe.node.context)
    for n in [*nodes.values(), probe.node]:
        ex.add_node(n)
    return ex


def _close(ex, nodes, probe):
    ex.shutdown()
    for n in [*nodes.values(), probe.node]:
        n.destroy_node()


@pytest.mark.parametrize("mode", ["sim"])
def test_an_actuation_node_not_activated_never_starts_the_run(mode):
    """Lockstep (and real time: the plant's clock starts with the first state): with every other start
    condition met, an unconfigured actuation node publishes no state; configure → activate through its
    lifecycle services starts the run, which then completes. Real time: 3 s wall without a state
    where a started run publishes one every 1 ms."""
    with ros_context() as ctx:
        nodes = build_graph(_case1(0.5, mode=mode), None, context=ctx, inactive=("actuation",))
        probe = Probe(ctx)
        ex = _spin_graph(nodes, probe)
        try:
            assert probe.state(ex, "actuation") == "unconfigured"
            assert probe.state(ex, "controller") == "active"
            spin_until(ex, lambda: False, 3.0)     # ≥ 10× the settle time (0.2 s) of the start conditions
            assert nodes["actuation"].gate._ready() is False and not nodes["actuation"].gate.started
            assert probe.x == [], "a state was published by an actuation node that is not active"
            assert nodes["actuation"].safety.stops.held().keys() == {"inactive"}
            assert probe.transition(ex, "actuation", "configure")
            spin_until(ex, lambda: False, 1.0)
            assert probe.x == [], "configured but not activated: the lockstep must not start"
            assert probe.transition(ex, "actuation", "activate")
            assert spin_until(ex, lambda: nodes["actuation"].done, 60.0), "the run did not complete once active"
            assert nodes["actuation"].exit_code == 0
        finally:
            _close(ex, nodes, probe)
    if mode == "sim":
        assert len(probe.x) == 501, "every state of the 0.5 s run (ticks 0..500)"
    else:   # one state per timer callback (catch-up steps are integrated without one): ≥ 1 per 5 ms
        assert len(probe.x) >= 100


def test_a_controller_not_activated_keeps_the_valves_neutral_in_lockstep():
    """Lockstep case 1 (2 s: the stroke starts at 0.5 s) with the controller left unconfigured: every valve
    command is neutral and the rod does not move; the graph itself runs (the actuation node is active)."""
    with ros_context() as ctx:
        nodes = build_graph(_case1(2.0), None, context=ctx, inactive=("controller",))
        probe = Probe(ctx)
        ex = _spin_graph(nodes, probe)
        try:
            assert spin_until(ex, lambda: nodes["actuation"].done, 120.0)
        finally:
            _close(ex, nodes, probe)
    assert len(probe.u) == 2000 and all(u == 0.0 for _, u in probe.u), "a valve command that is not neutral"
    x0 = probe.x[0][1]
    assert max(abs(x - x0) for _, x, _ in probe.x) < 1e-4 and max(abs(v) for *_, v in probe.x) < LOCKED_SPEED


@pytest.mark.timing          # a real-time graph on the wall clock
def test_deactivate_and_reactivate_in_real_time():
    """Real-time case 1 (PID, one process; the nodes configured and activated by build_graph): the
    actuation node deactivated through its change_state service while the rod moves → the rod is locked
    (|ẋ| < 2 mm/s in every state that arrives from 0.2 s after the answer on until the reactivation is
    asked for); activated again → it moves again within 2 s. The same for the controller, whose valve commands are then neutral
    from one control period (1 ms) + 20 ms of delivery slack after the answer on. Margins in wall time."""
    mapping = _case1(8.0, mode="realtime", controller={"kind": "pid"})   # PID: no /ehm/hydraulics at 1 kHz
    with ros_context() as ctx:
        nodes = build_graph(mapping, None, context=ctx)
        probe = Probe(ctx)
        ex = _spin_graph(nodes, probe)
        windows = {}
        try:
            for node in ("actuation", "controller"):
                assert spin_until(ex, lambda: probe.x and abs(probe.x[-1][2]) > MOVING_SPEED, 6.0), \
                    f"the rod does not move before deactivating the {node}"
                assert probe.transition(ex, node, "deactivate")
                t_off = time.time_ns()
                assert probe.state(ex, node) == "inactive" and nodes[node].estop
                spin_until(ex, lambda: False, 0.8)
                t_on = time.time_ns()
                assert probe.transition(ex, node, "activate")
                assert not nodes[node].estop
                spin_until(ex, lambda: any(ns > t_on and abs(v) > MOVING_SPEED for ns, _, v in probe.x), 2.0)
                windows[node] = (t_off, t_on)
        finally:
            _close(ex, nodes, probe)
    for node, (t_off, t_on) in windows.items():
        locked = [v for ns, v in probe.x_rx if t_off + LOCK_TIME * 1e9 < ns < t_on]
        # 0.6 s of states; under load the real-time node publishes one per timer callback (its catch-up
        # steps are integrated without one; seen: 17 under a load of 5 on 2 cores): at least 10
        assert len(locked) > 10, f"{node}: too few states while deactivated ({len(locked)})"
        assert max(abs(v) for v in locked) < LOCKED_SPEED, f"the rod moved with the {node} deactivated"
        assert any(ns > t_on and abs(v) > MOVING_SPEED for ns, _, v in probe.x), f"no motion after reactivating the {node}"
    t_off, t_on = windows["controller"]
    cmds = [u for ns, u in probe.u_rx if t_off + 0.021e9 < ns < t_on]
    assert cmds and all(u == 0.0 for u in cmds), "the controller sent a valve command that is not neutral while inactive"
    assert any(u != 0.0 for ns, u in probe.u if ns > t_on), "the valves never opened again after reactivating"
