"""Topic names and types of the graph (no ROS import): the table of the design contract (docs/design.md).

The names come from the declared schedule's ports (:data:`ehm.sim.schedule.PORTS`): relative names under
the graph's namespace (default ``/ehm``: ``/ehm/cylinder_states``; ``--namespace m1``: ``/m1/cylinder_states``).
``TOPICS`` and ``TOPIC_TYPES`` hold the names as they are in the default namespace; a node maps them to its
own namespace with :func:`node_topic` (the namespace ROS gives it: ``__ns:=`` or the constructor's).
"""

from __future__ import annotations

import importlib

from ehm.sim.schedule import TOPICS  # noqa: F401 (re-exported: the topic name of every port key)
from ehm.sim.schedule import (DEFAULT_NAMESPACE, GRAPH_GLOBAL, check_namespace, in_namespace,  # noqa: F401
                              resolve_topic, to_default_namespace)

#: ROS type of every topic (used by the recorder and the replay tool).
TOPIC_TYPES = {
    "/ehm/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/ehm/setpoints": "sensor_msgs/msg/JointState",
    "/ehm/planned": "ehm_msgs/msg/CylinderTrajectory",
    "/ehm/valve_commands": "ehm_msgs/msg/ValveCommand",
    "/ehm/cylinder_states": "sensor_msgs/msg/JointState",
    "/ehm/hydraulics": "ehm_msgs/msg/HydraulicState",
    "/ehm/controller_state": "ehm_msgs/msg/ControllerState",
    "/ehm/end_effector/desired": "geometry_msgs/msg/PoseStamped",
    "/ehm/end_effector/measured": "geometry_msgs/msg/PoseStamped",
    "/ehm/estop": "std_msgs/msg/Bool",
    "/clock": "rosgraph_msgs/msg/Clock",
}


#: Ports of the schedule read by the tool nodes outside it (the runner counts them in the lockstep's
#: start conditions, :meth:`ehm.sim.schedule.Schedule.wait_for`; each node subscribes by these keys).
TOOL_READS = {
    "description": ("planner_rate_states", "ee_desired"),
    # the live view's bridge (ehm.live.bridge, scripts/run.py --live): every topic of TOPIC_TYPES but /clock,
    # and the state extensions
    "live_bridge": tuple(k for k, t in TOPICS.items() if t in TOPIC_TYPES and k != "clock")
    + ("planner_rate_states", "state_batches"),
}


def tool_reads(tools) -> list[str]:
    """The schedule's ports read by ``tools`` (keys of TOOL_READS), in order; ValueError for an unknown tool."""
    unknown = sorted(set(tools) - set(TOOL_READS))
    if unknown:
        raise ValueError(f"unknown tool node(s) {unknown}; known: {sorted(TOOL_READS)}")
    return [p for t in tools for p in TOOL_READS[t]]


#: ROS type of the state extensions (not recorded; read by tool nodes)
EXTENSION_TYPES = {TOPICS["planner_rate_states"]: "sensor_msgs/msg/JointState",
                   TOPICS["state_batches"]: "ehm_msgs/msg/CylinderStateBatch"}

#: The control topics of the lockstep chain: the graph's QoS choice (best effort or reliable) and the
#: message-loss injection apply to them.
CONTROL_TOPICS = ("/ehm/planned", "/ehm/valve_commands", "/ehm/cylinder_states", "/ehm/hydraulics")


def node_topic(node, topic: str) -> str:
    """``topic`` (its name in the default namespace, e.g. ``TOPICS["estop"]``) in the namespace of ``node``
    (an rclpy node): the fully qualified name the node publishes or subscribes to."""
    return in_namespace(topic, node.get_namespace())


def message_class(msgtype: str):
    """'pkg/msg/Type' -> the rclpy message class."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise ValueError(f"cannot import message type {msgtype!r}: {exc}") from exc
