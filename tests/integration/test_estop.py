"""E-stop end to end (lockstep graph in-process): /ehm/estop true → every valve neutral within one control
period, the planner frozen at the measured state, the command node holding; release resumes without a jump."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rclpy

from ehm.nodes.common import TOPICS, make_executor, qos, time_to_ns
from ehm.nodes.qos import latched_qos
from ehm.nodes.inprocess import build_graph
from ehm.sim.scenario import deep_merge, load_scenario_mapping

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
T_ON, T_OFF = 1.5, 2.2       # [s] sim time of engaging / releasing (case 1 moves at ~0.2 m/s then)


def test_estop_stops_freezes_and_resumes_without_jump():
    from ehm_msgs.msg import CylinderTrajectory, ValveCommand
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool

    mapping = deep_merge(load_scenario_mapping(SCEN / "case1_constrained.yaml"), {"duration": 3.5})
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        nodes = build_graph(mapping, None, context=ctx)
        drv = rclpy.create_node("estop_driver", context=ctx)
        pub = drv.create_publisher(Bool, TOPICS["estop"], latched_qos())
        rec = {"u": [], "plan": [], "x": []}
        sent = {}

        def on_state(m):
            k = time_to_ns(m.header.stamp) // 1_000_000
            rec["x"].append((k, m.position[0], m.velocity[0]))
            for name, t, val in (("on", T_ON, True), ("off", T_OFF, False)):
                if name not in sent and k >= round(t * 1000):
                    pub.publish(Bool(data=val))
                    sent[name] = k

        drv.create_subscription(JointState, TOPICS["cylinder_states"], on_state, qos())
        drv.create_subscription(ValveCommand, TOPICS["valve_commands"], lambda m: rec["u"].append(
            (time_to_ns(m.header.stamp) // 1_000_000, m.command[0])), qos())
        drv.create_subscription(CylinderTrajectory, TOPICS["planned"], lambda m: rec["plan"].append(
            (time_to_ns(m.header.stamp) // 1_000_000, m.position[0], m.velocity[0])), qos())
        ex = make_executor("single", context=ctx)
        for n in [*nodes.values(), drv]:
            ex.add_node(n)
        while not nodes["actuation"].done:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown()
        for n in [*nodes.values(), drv]:
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)

    k_on, k_off = sent["on"], sent["off"]
    u = dict(rec["u"])
    x = {k: (p, v) for k, p, v in rec["x"]}
    plan = {k: (p, v) for k, p, v in rec["plan"]}
    assert abs(u[k_on - 1]) > 0.01, "the valve was open before the e-stop"
    # every valve neutral within one control period of the e-stop arriving, and for as long as it is engaged
    assert all(u[k] == 0.0 for k in range(k_on + 1, k_off)), "valve not neutral during the e-stop"
    # the machine stops (hydraulically locked): |ẋ| small within 0.2 s
    assert max(abs(x[k][1]) for k in range(k_on + 200, k_off)) < 2e-3
    # planner frozen at the measured state: resting samples at the measured position
    frozen = [k for k in plan if k_on + 10 < k < k_off]
    assert frozen and all(plan[k][1] == 0.0 for k in frozen)
    assert all(abs(plan[k][0] - x[k][0]) < 1e-12 for k in frozen)
    # release without a jump: the reference starts at the measured state, the command stays small at first
    after = sorted(k for k in plan if k >= k_off)[:3]
    assert abs(plan[after[0]][0] - x[after[0]][0]) < 1e-3
    assert max(abs(u[k]) for k in range(k_off, k_off + 20)) < 0.2
    # and the motion resumes (the profile continues where it was paused)
    assert max(abs(x[k][1]) for k in range(k_off + 300, k_off + 1000)) > 0.05
