"""The table of topics <-> ports of the declared schedule: message type and QoS class of every port, and
the converters of the layers' inputs that are not plain measurements (each raises ValueError naming the
field for a message it must not trust)."""

from __future__ import annotations

import math

import numpy as np
from ehm_msgs.msg import ControllerState, CylinderStateBatch, CylinderTrajectory, HydraulicState, ValveCommand
from geometry_msgs.msg import PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool, Header

from ehm.command.setpoints import Setpoint
from ehm.nodes.convert import finite_array, reorder
from ehm.nodes.topics import CONTROL_TOPICS, TOPICS

#: ROS message class of every port (ehm.sim.schedule.PORTS)
MESSAGES = {
    "cmd_vel": TwistStamped, "setpoints": JointState, "planned": CylinderTrajectory,
    "valve_commands": ValveCommand, "cylinder_states": JointState, "planner_rate_states": JointState,
    "state_batches": CylinderStateBatch, "hydraulics": HydraulicState, "controller_state": ControllerState,
    "ee_desired": PoseStamped, "ee_measured": PoseStamped, "estop": Bool, "clock": Clock,
    "heartbeat": Header, "diagnostics": DiagnosticArray,
}

#: QoS class of a port: "control" (the graph's reliable/best-effort choice and, on publishers, message-loss
#: injection), "fast" (the graph's QoS choice, no loss: the lockstep helper topics), "operator" (depth 10),
#: "latched" (reliable, transient local, depth 1: the e-stop), else the default deep reliable history
QOS_CLASS = {**{k: "control" for k, t in TOPICS.items() if t in CONTROL_TOPICS},
             "planner_rate_states": "fast", "state_batches": "fast", "estop": "latched", "cmd_vel": "operator",
             "heartbeat": "operator", "diagnostics": "operator"}


def setpoint_from_msg(names, msg) -> Setpoint:
    """A /ehm/setpoints JointState as a Setpoint (x_d [m], ẋ_d [m/s]; no velocity = 0)."""
    idx = reorder(msg.name, names, "setpoints")
    x = finite_array(msg.position, len(names), "setpoints.position")[idx]
    v = (finite_array(msg.velocity, len(names), "setpoints.velocity")[idx]
         if len(msg.velocity) else np.zeros(len(names)))
    return Setpoint(tuple(names), x, v)


def valve_from_msg(names, mode: str, msg) -> np.ndarray:
    """A /ehm/valve_commands ValveCommand as the command array (its mode must be the plant's)."""
    if msg.mode != mode:
        raise ValueError(f"mode '{msg.mode}' but the plant takes '{mode}'")
    idx = reorder(msg.name, names, "valve_commands")
    return finite_array(msg.command, len(names), "valve_commands.command")[idx]


def twist_from_msg(msg) -> tuple[float, float, float]:
    """(ẋ, ż [m/s], pitch rate [rad/s]) of a /ehm/cmd_vel TwistStamped (linear.x, linear.z, angular.y)."""
    vals = (msg.twist.linear.x, msg.twist.linear.z, msg.twist.angular.y)
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"non-finite values {vals}")
    return vals
