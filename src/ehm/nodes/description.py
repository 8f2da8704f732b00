"""Description node: the machine for ROS tools (RViz, Foxglove), from the ROS-free :mod:`ehm.description`.

Publishes, from the measured cylinder states of the planner ticks (/ehm/cylinder_states/planner_rate, in
lockstep and in real time), at the rates of ``config/description/visual.yaml`` (``publishing``):

- ``/joint_states`` (sensor_msgs/JointState): every movable joint of the URDF — the arm's revolute
  joints [rad], the cylinders' swings [rad] and rods [m] (the rig: its prismatic joint ``cylinder``),
  velocities, efforts (joint torques [N m] and cylinder forces [N]);
- ``/tf`` (tf2_msgs/TFMessage): the movable joints' transforms; ``/tf_static`` once (transient local);
- ``/robot_description`` (std_msgs/String, transient local): the URDF generated from the machine YAML
  (velocity limits = the planner's bounds, as a goal may ask);
- ``/ehm/markers`` (visualization_msgs/MarkerArray): cylinders, payload, the measured and desired tool
  paths (/ehm/end_effector/desired), the tipping state: the static tipping moment of the plant's model
  at the measured pose (the same model and value as HydraulicState.tipping_moment, without subscribing
  the 1 kHz /ehm/hydraulics: every reader of a chain topic costs its publisher a delivery per tick).

Stamps are the states' stamps (sim time in lockstep). The node is outside the lockstep chain: the
graph never waits for it. Parameters: ``scenario`` and ``node`` as every node, plus ``description:
{visual: <file>}`` (default config/description/visual.yaml).
"""

from __future__ import annotations

import sys

from rclpy.node import Node

from ehm.nodes.topics import TOOL_READS
from ehm.nodes.common import (TOPICS, decimated_subscription, header, node_config, node_kwargs, qos, run_node,
                              time_to_ns)
from ehm.nodes.graph import node_setup
from ehm.nodes.topics import node_topic

#: Topics of the description node, as in the default namespace (:func:`ehm.nodes.topics.in_namespace`: the
#: machine-wide tool topics stay absolute there and go under any other namespace).
DESCRIPTION_TOPICS = {"joint_states": "/joint_states", "tf": "/tf", "tf_static": "/tf_static",
                      "robot_description": "/robot_description", "markers": "/ehm/markers"}
#: History depth of /joint_states, /tf and /ehm/markers (the tools' usual depth for /tf).
TOOLS_QOS_DEPTH = 100


def transform_msg(ns: int, tf):
    from geometry_msgs.msg import TransformStamped

    m = TransformStamped(header=header(ns, tf.parent), child_frame_id=tf.child)
    m.transform.translation.x, m.transform.translation.y, m.transform.translation.z = tf.translation
    (m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z,
     m.transform.rotation.w) = tf.rotation
    return m


MARKER_TYPES = {"cylinder": 3, "sphere": 2, "line_strip": 4, "line_list": 5, "text_view_facing": 9}


def marker_msg(ns: int, spec):
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker

    m = Marker(header=header(ns, spec.frame_id), ns=spec.ns, id=int(spec.id), type=MARKER_TYPES[spec.type],
               action=Marker.ADD, text=spec.text)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in spec.position)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = \
        (float(v) for v in spec.orientation)
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in spec.scale)
    m.color = ColorRGBA(r=float(spec.color[0]), g=float(spec.color[1]), b=float(spec.color[2]), a=float(spec.color[3]))
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in spec.points]
    return m


class DescriptionNode(Node):
    def __init__(self, **kwargs):
        super().__init__("description", **node_kwargs(**kwargs))
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage
        from visualization_msgs.msg import MarkerArray

        from ehm.config import from_mapping
        from ehm.nodes.common import measurement_from_msgs
        from ehm.sim import build

        cfg = node_config(self)
        self.setup = node_setup(cfg)
        sc = self.setup.scenario
        self.executor_kind = self.setup.options.executor
        from ehm.description.view import DescriptionConfig

        dcfg = from_mapping(DescriptionConfig, cfg.get("description", {}), "description")
        from ehm.description.view import build_view

        with build.section("description"):
            self.view, self.urdf = build_view(sc, dcfg.visual)
        self.names = tuple(sc.names)
        from ehm.nodes.common import reorder

        self._measurement, self._reorder = measurement_from_msgs, reorder
        self._JointState, self._TFMessage, self._MarkerArray = JointState, TFMessage, MarkerArray
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_js = self.create_publisher(JointState, node_topic(self, DESCRIPTION_TOPICS["joint_states"]), TOOLS_QOS_DEPTH)
        self.pub_tf = self.create_publisher(TFMessage, node_topic(self, DESCRIPTION_TOPICS["tf"]), TOOLS_QOS_DEPTH)
        self.pub_static = self.create_publisher(TFMessage, node_topic(self, DESCRIPTION_TOPICS["tf_static"]), latched)
        self.pub_urdf = self.create_publisher(String, node_topic(self, DESCRIPTION_TOPICS["robot_description"]), latched)
        self.pub_markers = self.create_publisher(MarkerArray, node_topic(self, DESCRIPTION_TOPICS["markers"]), TOOLS_QOS_DEPTH)
        self.pub_urdf.publish(String(data=self.urdf))
        self.pub_static.publish(TFMessage(transforms=[transform_msg(0, t) for t in self.view.tree.static_transforms()]))
        opts = self.setup.options
        # the planner-tick states (100 Hz, lockstep and real time): no reader more on the 1 kHz chain topic
        states, desired = TOOL_READS["description"]   # the runner counts these readers at the lockstep start
        decimated_subscription(self, JointState, node_topic(self, TOPICS[states]), self._on_state, opts,
                               self.view.wants_state)
        self.create_subscription(PoseStamped, node_topic(self, TOPICS[desired]), self._on_desired, qos(10))
        self.published = 0
        self.get_logger().info(f"description: {len(self.view.tree.links)} links, publishing /joint_states and /tf "
                               f"at {self.view.rates.joint_states:g} Hz, markers at {self.view.rates.markers:g} Hz")

    def _on_state(self, msg):
        try:
            meas = self._measurement(self.names, msg, None)
            force = self._floats(msg.effort, len(self.names))
            if force is not None:
                force = [force[i] for i in self._reorder(msg.name, self.names, "cylinder_states")]
        except ValueError as exc:
            self.get_logger().error(f"invalid cylinder state: {exc}", throttle_duration_sec=1.0)
            return
        ns = time_to_ns(msg.header.stamp)
        out = self.view.state(ns, meas.position, meas.velocity, force)
        if out is None:
            return
        js, tfs, markers = out
        self.pub_js.publish(self._JointState(header=header(ns), name=list(js.name), position=list(js.position),
                                             velocity=list(js.velocity), effort=list(js.effort)))
        self.pub_tf.publish(self._TFMessage(transforms=[transform_msg(ns, t) for t in tfs]))
        if markers is not None:
            self.pub_markers.publish(self._MarkerArray(markers=[marker_msg(ns, m) for m in markers]))
        self.published += 1

    @staticmethod
    def _floats(values, n):
        """The efforts (cylinder forces [N]) in the names' order, or None if absent or not finite."""
        import math

        vals = [float(v) for v in values]
        return vals if len(vals) == n and all(math.isfinite(v) for v in vals) else None

    def _on_desired(self, msg):
        self.view.set_desired_pose(msg.pose.position)


def main(argv=None) -> int:
    return run_node(DescriptionNode, argv)


if __name__ == "__main__":
    sys.exit(main())
