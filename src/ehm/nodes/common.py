"""Shared plumbing of the ehm rclpy nodes, by concern in modules of their own; this module re-exports
them for existing imports:

- :mod:`ehm.nodes.topics`: topic names and types; :mod:`ehm.nodes.qos`: QoS and control-topic
  publishers/subscriptions; :mod:`ehm.nodes.faults`: message-loss injection; :mod:`ehm.nodes.cdr`: header
  stamps of serialised messages; :mod:`ehm.nodes.params`: parameters; :mod:`ehm.nodes.convert`: messages
  <-> signals; :mod:`ehm.nodes.process`: process runner and supervisor watchdog.

The timing model (lockstep on sim time, real time on wall-clock timers) is declared in
:mod:`ehm.sim.schedule` and described in docs/design.md.
"""

from ehm.nodes.cdr import stamp_ns  # noqa: F401
from ehm.nodes.convert import (StateBatch, batch_measurements, controller_state_msg, finite_array,  # noqa: F401
                               header, hydraulics_msg, joint_state_msg, measurement_from_msgs, measurement_msgs,
                               ns_to_time, planned_from_msg, planned_msg, pose_msg, reorder, state_msg,
                               time_to_ns, valve_msg)
from ehm.nodes.faults import LossyPublisher  # noqa: F401
from ehm.nodes.params import load_config, node_config, node_kwargs, parameter_overrides  # noqa: F401
from ehm.nodes.process import (OK_CHECK_PERIOD, SUPERVISOR_CHECK_PERIOD, make_executor, run_node,  # noqa: F401
                               _alive, _supervisor_pid)
from ehm.nodes.qos import (QOS_DEPTH, control_publisher, control_subscription, decimated_subscription,  # noqa: F401
                           qos)
from ehm.nodes.topics import CONTROL_TOPICS, TOPIC_TYPES, TOPICS, message_class  # noqa: F401
