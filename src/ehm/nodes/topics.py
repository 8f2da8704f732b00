"""Topic names and types of the graph (no ROS import): the table of the design contract (docs/design.md).

The names come from the declared schedule's ports (:data:`ehm.sim.schedule.PORTS`).
"""

from __future__ import annotations

import importlib

from ehm.sim.schedule import TOPICS  # noqa: F401 (re-exported: the topic name of every port key)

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
TOOL_READS = {"description": ("planner_rate_states", "ee_desired")}

#: The control topics of the lockstep chain: the graph's QoS choice (best effort or reliable) and the
#: message-loss injection apply to them.
CONTROL_TOPICS = ("/ehm/planned", "/ehm/valve_commands", "/ehm/cylinder_states", "/ehm/hydraulics")


def message_class(msgtype: str):
    """'pkg/msg/Type' -> the rclpy message class."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise ValueError(f"cannot import message type {msgtype!r}: {exc}") from exc
