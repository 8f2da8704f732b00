"""The description node alone, in-process, for the single-cylinder rig (case 1): states fed on its input topic
come out as /joint_states and /tf on the publication grid; /robot_description and /tf_static are latched
(a late subscriber gets them); a NaN state is rejected with an ERROR and publishes nothing."""

from __future__ import annotations

from pathlib import Path

import pytest
import rclpy

from ehm.nodes.common import TOPICS, joint_state_msg, make_executor, parameter_overrides, qos
from ehm.sim.scenario import expand_variants, load_scenario_mapping

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def test_rig_description_node(capfd):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage
    from urdf_parser_py.urdf import URDF
    from visualization_msgs.msg import MarkerArray

    from ehm.nodes.description import DescriptionNode
    from ros_helpers import spin_until

    mapping = next(iter(expand_variants(load_scenario_mapping(SCEN / "case1_constrained.yaml")).values()))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = DescriptionNode(context=ctx, parameter_overrides=parameter_overrides({"scenario": mapping, "node": {}}))
        drv = rclpy.create_node("description_driver", context=ctx)
        pub = drv.create_publisher(JointState, TOPICS["planner_rate_states"], qos())
        got = {"js": [], "tf": [], "markers": [], "urdf": [], "static": []}
        drv.create_subscription(JointState, "/joint_states", got["js"].append, 100)
        drv.create_subscription(TFMessage, "/tf", got["tf"].append, 100)
        drv.create_subscription(MarkerArray, "/ehm/markers", got["markers"].append, 100)
        ex = make_executor("single", context=ctx)
        ex.add_node(node)
        ex.add_node(drv)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 10.0)
        for k in range(0, 11):                           # planner ticks 0..100 ms: 50 Hz -> 0, 20, ..., 100 ms
            pub.publish(joint_state_msg(k * 10_000_000, ["cylinder"], [0.1 + 0.001 * k], [0.1], [2000.0]))
        pub.publish(joint_state_msg(120_000_000, ["cylinder"], [float("nan")], [0.0], [0.0]))
        assert spin_until(ex, lambda: len(got["js"]) >= 6, 10.0)
        spin_until(ex, lambda: False, 0.5)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        drv.create_subscription(String, "/robot_description", lambda m: got["urdf"].append(m.data), latched)
        drv.create_subscription(TFMessage, "/tf_static", got["static"].append, latched)
        assert spin_until(ex, lambda: got["urdf"] and got["static"], 10.0)
        ex.shutdown()
        node.destroy_node()
        drv.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    stamps = [m.header.stamp.nanosec for m in got["js"]]
    assert stamps == [0, 20_000_000, 40_000_000, 60_000_000, 80_000_000, 100_000_000]
    assert [list(m.name) for m in got["js"]] == [["cylinder"]] * 6
    assert [m.position[0] for m in got["js"]] == pytest.approx([0.1, 0.102, 0.104, 0.106, 0.108, 0.110])
    assert got["js"][0].effort[0] == 2000.0
    # /tf: the rod's frame rises by exactly the extension
    z = [m.transforms[0].transform.translation.z for m in got["tf"]]
    assert z[-1] - z[0] == pytest.approx(0.010, abs=1e-12)
    assert [m.markers[0].header.stamp.nanosec for m in got["markers"]] == [0, 100_000_000]     # 10 Hz
    robot = URDF.from_xml_string(got["urdf"][0])
    assert [j.name for j in robot.joints if j.type == "prismatic"] == ["cylinder"]
    assert "invalid cylinder state" in capfd.readouterr().err
