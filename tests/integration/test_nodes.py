"""Each node spun alone in-process against a test driver that plays the rest of the lockstep graph:
outputs equal the core layers' for the same inputs; bad inputs are rejected with the documented fallback."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import rclpy
from ehm_msgs.msg import CylinderTrajectory, HydraulicState, ValveCommand
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from ehm.nodes.common import TOPICS, joint_state_msg, measurement_msgs, parameter_overrides, planned_msg, qos
from ehm.sim import build
from ehm.sim.layers import CommandLayer, PlanningLayer, tick_time
from ehm.sim.scenario import deep_merge, load_scenario_mapping, scenario_from_mapping
from ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
PERIOD_NS = 1_000_000


def _mapping(duration=0.5):
    return deep_merge(load_scenario_mapping(SCEN / "case1_constrained.yaml"), {"duration": duration})


class Driver:
    """A test node publishing/collecting on the ehm topics."""

    def __init__(self, ctx):
        self.node = rclpy.create_node("driver", context=ctx)
        self.got = {}
        self.pubs = {}

    def pub(self, topic, msgtype):
        self.pubs[topic] = self.node.create_publisher(msgtype, topic, qos())
        return self.pubs[topic]

    def sub(self, topic, msgtype):
        self.got[topic] = []
        self.node.create_subscription(msgtype, topic, self.got[topic].append, qos())


def _spin_setup(ctx, *nodes):
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    return ex


def _state_msgs(ns, names, meas, plant):
    head, rod = build.cylinder_areas(plant)
    return measurement_msgs(ns, names, meas, head, rod)


def test_planner_node_matches_core_and_rejects_bad_setpoints():
    from ehm.nodes.planner import PlannerNode

    mapping = _mapping(0.5)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    meas = plant.measure()
    core = PlanningLayer(build.build_planner(sc), sc.names, sc.command.reference_hold, 1.0 / sc.rates.command)
    core.reset(meas)
    with ros_context() as ctx:
        node = PlannerNode(context=ctx, parameter_overrides=parameter_overrides({"scenario": mapping}))
        d = Driver(ctx)
        ps, psp = d.pub(node.state_topic, JointState), d.pub(TOPICS["setpoints"], JointState)
        d.sub(TOPICS["planned"], CylinderTrajectory)
        ex = _spin_setup(ctx, node, d.node)
        assert spin_until(ex, lambda: node.count_subscribers(TOPICS["setpoints"]) >= 1 and
                          d.node.count_subscribers(TOPICS["planned"]) >= 1, 10)
        expected = []
        for k in range(0, 200, 10):
            ns, t = k * PERIOD_NS, tick_time(k, PERIOD_NS)
            if k % 50 == 0:
                target = 0.05 + 0.001 * k
                if k == 100:   # bad setpoints: NaN, wrong name, wrong length -> rejected, last target kept
                    for bad in (joint_state_msg(ns, ["cylinder"], [math.nan]),
                                joint_state_msg(ns, ["boom"], [0.3]),
                                joint_state_msg(ns, ["cylinder", "x"], [0.3, 0.3])):
                        psp.publish(bad)
                    ok_sp = None
                else:
                    ok_sp = joint_state_msg(ns, ["cylinder"], [target], [0.0])
                    psp.publish(ok_sp)
                from ehm.command import Setpoint

                if ok_sp is not None:
                    core.set_setpoint(t, Setpoint(("cylinder",), [target], [0.0]))
            js, _ = _state_msgs(ns, sc.names, meas, plant)
            ps.publish(js)
            expected.append(core.tick(t))
            n_exp = len(expected)
            assert spin_until(ex, lambda: len(d.got[TOPICS["planned"]]) >= n_exp, 10), f"no plan for tick {k}"
        got = d.got[TOPICS["planned"]]
        assert len(got) == len(expected)
        for m, e in zip(got, expected):
            assert list(m.position) == e.position.tolist() and list(m.acceleration) == e.acceleration.tolist()
            assert list(m.velocity_max) == [0.2]
        assert node.errors >= 3
        ex.shutdown()
        node.destroy_node()


def _controller_rig(ctx, mapping, options=None):
    """A controller node and a driver publishing state, hydraulics and plan and collecting the valve
    commands, connected: (node, driver, (state, hydraulics, plan) publishers, executor)."""
    from ehm.nodes.controller import ControllerNode

    node = ControllerNode(context=ctx, parameter_overrides=parameter_overrides(
        {"scenario": mapping, "node": {"authorised_publishers": ["driver"], **dict(options or {})}}))
    d = Driver(ctx)
    pubs = (d.pub(TOPICS["cylinder_states"], JointState), d.pub(TOPICS["hydraulics"], HydraulicState),
            d.pub(TOPICS["planned"], CylinderTrajectory))
    d.sub(TOPICS["valve_commands"], ValveCommand)
    ex = _spin_setup(ctx, node, d.node)
    assert spin_until(ex, lambda: node.count_subscribers(TOPICS["planned"]) >= 1 and
                      d.node.count_subscribers(TOPICS["valve_commands"]) >= 1 and
                      d.node.count_subscribers(TOPICS["hydraulics"]) >= int(node.reads_hydraulics), 10)
    return node, d, pubs, ex


def test_controller_node_neutral_on_stale_plan_and_bad_feedback():
    mapping = _mapping(1.0)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    with ros_context() as ctx:
        node, d, (ps, ph, pp), ex = _controller_rig(ctx, mapping, {"input_timeout": 0.02, "lockstep_timeout": 0.3})
        planner = PlanningLayer(build.build_planner(sc), sc.names)
        meas = plant.measure()
        planner.reset(meas)
        from ehm.command import Setpoint

        planner.set_setpoint(0.0, Setpoint(("cylinder",), [0.2], [0.0]))
        cmds = d.got[TOPICS["valve_commands"]]
        for k in range(60):
            ns = k * PERIOD_NS
            meas = plant.measure()
            js, hs = _state_msgs(ns, sc.names, meas, plant)
            if k == 5:
                js.velocity = [math.nan]                      # bad feedback -> neutral for this tick
            if k % 10 == 0 and k < 30:                        # the planner goes silent after t = 0.02 s
                pp.publish(planned_msg(ns, sc.names, planner.tick(tick_time(k, PERIOD_NS))))
            ps.publish(js)
            ph.publish(hs)
            assert spin_until(ex, lambda: len(cmds) >= k + 1, 10), f"no command for tick {k}"
            plant.step(np.array(cmds[-1].command), 1e-3)
        u = np.array([c.command[0] for c in cmds])
        assert u[5] == 0.0 and np.any(u[:5] != 0.0)
        # last plan at t = 0.02 s; stale once older than 0.02 s -> neutral from t > 0.04 s (tick 41 on)
        assert np.all(u[41:] == 0.0) and np.any(u[30:40] != 0.0)
        ex.shutdown()
        node.destroy_node()


def _arm_mapping(variant: str, duration: float = 0.5):
    from ehm.sim.scenario import expand_variants

    data = deep_merge(load_scenario_mapping(SCEN / "arm_square.yaml"), {"duration": duration})
    return expand_variants(data)[variant]


@pytest.mark.parametrize("variant", ["C1_no_pressure_feedback", "C3"])
def test_flow_controller_node_needs_no_hydraulics(variant):
    """A law that reads no pressures (lightweight without pressure feedback, open loop): the node does not subscribe to
    /ehm/hydraulics, acts on state + plan alone, and commands exactly what the core controller commands
    from the full measurement (pressures included)."""
    from ehm.signals import PlannedSample
    from ehm.sim.layers import ControlLayer

    if variant == "C1_no_pressure_feedback":
        mapping = deep_merge(_arm_mapping("C1"), {"controller": {"overrides": {"pressure_damping": 0.0}}})
    else:
        mapping = _arm_mapping(variant)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    meas = plant.measure()
    assert np.all(np.isfinite(meas.head_pressure))
    n = len(sc.names)
    sample = PlannedSample(meas.position + np.array([0.01, -0.02, 0.005]), np.array([0.02, -0.03, 0.01]),
                           np.zeros(n), np.full(n, -0.1), np.full(n, 0.1), np.full(n, -1.0), np.full(n, 1.0))
    core = ControlLayer(build.build_controller(sc), sc.names)
    core.reset(meas)
    core.set_plan(0.0, sample)
    _, expected = core.tick(0.0, meas, 1e-3)
    with ros_context() as ctx:
        node, d, (ps, _, pp), ex = _controller_rig(ctx, mapping)
        assert node.reads_hydraulics is False
        assert d.node.count_subscribers(TOPICS["hydraulics"]) == 0
        js, _ = _state_msgs(0, sc.names, meas, plant)
        pp.publish(planned_msg(0, sc.names, sample))
        ps.publish(js)
        cmds = d.got[TOPICS["valve_commands"]]
        assert spin_until(ex, lambda: len(cmds) >= 1, 10), "no command without /ehm/hydraulics"
        assert list(cmds[0].command) == expected.command.tolist() and np.any(expected.command != 0.0)
        ex.shutdown()
        node.destroy_node()


def test_arc_controller_node_waits_for_hydraulics():
    """ARC reads the chamber pressures: tick 0 waits for /ehm/hydraulics."""
    mapping = _mapping(0.5)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    with ros_context() as ctx:
        node, d, (ps, ph, pp), ex = _controller_rig(ctx, mapping)
        assert node.reads_hydraulics is True
        planner = PlanningLayer(build.build_planner(sc), sc.names)
        meas = plant.measure()
        planner.reset(meas)
        js, hs = _state_msgs(0, sc.names, meas, plant)
        pp.publish(planned_msg(0, sc.names, planner.tick(0.0)))
        ps.publish(js)
        cmds = d.got[TOPICS["valve_commands"]]
        assert not spin_until(ex, lambda: len(cmds) >= 1, 0.3), "acted without the pressures"
        ph.publish(hs)
        assert spin_until(ex, lambda: len(cmds) >= 1, 10)
        ex.shutdown()
        node.destroy_node()


def test_actuation_node_rejects_bad_commands_and_goes_neutral_without_commands():
    from ehm.nodes.actuation import ActuationNode

    mapping = _mapping(0.2)
    sc = scenario_from_mapping(mapping)
    with ros_context() as ctx:
        node = ActuationNode(context=ctx, parameter_overrides=parameter_overrides(
            {"scenario": mapping, "node": {"wait_for": ["/ehm/cylinder_states:1"], "settle_time": 0.05,
                                           "lockstep_timeout": 0.2, "authorised_publishers": ["driver"]}}))
        d = Driver(ctx)
        pc = d.pub(TOPICS["valve_commands"], ValveCommand)
        d.sub(TOPICS["cylinder_states"], JointState)
        d.sub(TOPICS["planner_rate_states"], JointState)
        from ehm_msgs.msg import CylinderStateBatch

        d.sub(TOPICS["state_batches"], CylinderStateBatch)
        ex = _spin_setup(ctx, node, d.node)
        states = d.got[TOPICS["cylinder_states"]]
        slow = d.got[TOPICS["planner_rate_states"]]
        ref = build.build_plant(sc.plant)
        assert spin_until(ex, lambda: len(states) >= 1, 10)
        from ehm.nodes.common import valve_msg

        for k in range(20):
            ns = k * PERIOD_NS
            if k == 10:
                msg = valve_msg(ns, ["cylinder"], [math.nan], "spool")          # NaN -> neutral
            elif k == 11:
                msg = valve_msg(ns, ["boom"], [0.5], "spool")                 # unknown name -> neutral
            elif k == 12:
                msg = valve_msg(ns, ["cylinder"], [0.5], "flow")              # wrong mode -> neutral
            elif k == 13:
                msg = valve_msg(ns, ["cylinder", "x"], [0.5, 0.5], "spool")   # wrong length -> neutral
            else:
                msg = valve_msg(ns, ["cylinder"], [0.3], "spool")
            pc.publish(msg)
            ref.step(np.array([0.3 if (k < 10 or k > 13) else 0.0]), 1e-3)
            assert spin_until(ex, lambda: len(states) >= k + 2, 10), f"no state for tick {k + 1}"
            assert list(states[-1].position) == [ref.measure().position[0]], f"tick {k + 1}"
        # then the controller goes silent: after lockstep_timeout the plant runs on with neutral valves
        assert spin_until(ex, lambda: node.done, 20)
        # done = every subscriber acknowledged the last state; the driver's executor may still have to take
        # them (the node is done as soon as the acks are in, whatever the driver has processed)
        assert spin_until(ex, lambda: len(states) >= 201, 10)
        for k in range(20, 200):
            ref.step(np.array([0.0]), 1e-3)
        assert list(states[-1].position) == [ref.measure().position[0]]
        assert len(states) == 201
        assert node._errors >= 4
        # the planner-rate topic: exactly the states of the planner ticks, the same messages
        every = sc.rates.planner_every
        assert spin_until(ex, lambda: len(slow) >= 200 // every + 1, 10)
        at_ticks = [m for m in states if (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) // PERIOD_NS % every == 0]
        assert [(m.header.stamp, list(m.position), list(m.velocity), list(m.effort)) for m in slow] == \
            [(m.header.stamp, list(m.position), list(m.velocity), list(m.effort)) for m in at_ticks]
        # the batches: every state exactly once, in order, closed on the planner ticks and after the last
        batches = d.got[TOPICS["state_batches"]]
        assert spin_until(ex, lambda: sum(len(b.stamp) for b in batches) >= len(states), 10)
        flat = [(t, b.position[j], b.velocity[j], b.effort[j]) for b in batches for j, t in enumerate(b.stamp)]
        assert flat == [(m.header.stamp, m.position[0], m.velocity[0], m.effort[0]) for m in states]
        ends = [(b.header.stamp.sec * 10**9 + b.header.stamp.nanosec) // PERIOD_NS for b in batches]
        assert ends == list(range(0, 200, every)) + [200]
        assert all(b.header.stamp == b.stamp[-1] for b in batches)
        ex.shutdown()
        node.destroy_node()


def test_command_node_setpoints_equal_core():
    from ehm.nodes.command import CommandNode

    mapping = _mapping(0.5)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    core = CommandLayer(build.build_source(sc))
    meas = plant.measure()
    core.reset(meas)
    with ros_context() as ctx:
        node = CommandNode(context=ctx, parameter_overrides=parameter_overrides({"scenario": mapping}))
        d = Driver(ctx)
        ps = d.pub(node.state_topic, JointState)
        d.sub(TOPICS["setpoints"], JointState)
        ex = _spin_setup(ctx, node, d.node)
        assert spin_until(ex, lambda: d.node.count_subscribers(node.state_topic) >= 1 and
                          d.node.count_subscribers(TOPICS["setpoints"]) >= 1, 10)
        sps = d.got[TOPICS["setpoints"]]
        for k in range(0, 500, 10):
            js, _ = _state_msgs(k * PERIOD_NS, sc.names, meas, plant)
            ps.publish(js)
            if k % 50 == 0:
                n = k // 50 + 1
                assert spin_until(ex, lambda: len(sps) >= n, 10)
                e = core.tick(tick_time(k, PERIOD_NS))
                assert list(sps[-1].position) == e.position.tolist()
                assert list(sps[-1].velocity) == e.velocity.tolist()
        ex.shutdown()
        node.destroy_node()
