"""Command node: the command layer. Publishes cylinder setpoints (x_d, ẋ_d) on /ehm/setpoints at the
command rate (20 Hz), the desired tool pose on /ehm/end_effector/desired and the measured one (FK of
/ehm/cylinder_states) on /ehm/end_effector/measured. Mode from the scenario's ``command`` section:

- ``profile``: 1-D desired trajectory of the single-cylinder rig;
- ``task``: task-space path of the tool point (e.g. the 12 s square) through the IK;
- ``teleop``: /ehm/cmd_vel (TwistStamped: linear.x, linear.z [m/s], angular.y [rad/s] tool pitch)
  integrated into a desired tool pose, clipped to the speed limits and the workspace; no command for
  longer than the teleop timeout → hold. NaN/inf twists are rejected with a logged error.

/ehm/estop true → hold the measured positions (the source's clock stops); on release the source resumes
where it stopped (teleop: from the measured pose). Lockstep: the node acts on the state messages stamped
at command ticks, from /ehm/cylinder_states/planner_rate (deserialised at command ticks only); where it
publishes the measured tool pose of every tick (the arm) it takes those states from the batches on
/ehm/cylinder_states/batch: pose for pose the same output, at a tenth of the wake-ups. Realtime: every
state from /ehm/cylinder_states.
"""

from __future__ import annotations

import math
import sys
import time

from rclpy.node import Node

from ehm.nodes.common import (TOPICS, batch_measurements, control_subscription, decimated_subscription, joint_state_msg,
                              measurement_from_msgs, node_config, node_kwargs, pose_msg, qos, run_node, time_to_ns)
from ehm.nodes.graph import node_setup
from ehm.sim import build
from ehm.sim.layers import CommandLayer, tick_time


class CommandNode(Node):
    def __init__(self, **kwargs):
        super().__init__("command", **node_kwargs(**kwargs))
        self.setup = node_setup(node_config(self))
        sc = self.setup.scenario
        self.executor_kind = self.setup.options.executor
        self.names = tuple(sc.names)
        with build.section("plant"):
            kin = build.build_kinematics(sc.plant)
        with build.section("command"):
            self.layer = CommandLayer(build.build_source(sc, kin), kin)
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from sensor_msgs.msg import JointState

        self.pub_sp = self.create_publisher(JointState, TOPICS["setpoints"], qos())
        self.pub_desired = self.create_publisher(PoseStamped, TOPICS["ee_desired"], qos())
        self.pub_measured = self.create_publisher(PoseStamped, TOPICS["ee_measured"], qos())
        from ehm_msgs.msg import CylinderStateBatch

        #: where the measured states for the tool pose come from, if not from ``state_topic``
        self.pose_state_topic = None
        if self.setup.lockstep:
            # the command ticks' states: the planner-tick states, deserialised at command ticks only
            # (command ticks are planner ticks: the rates have integer ratios)
            self.state_topic = TOPICS["planner_rate_states"]
            decimated_subscription(self, JointState, self.state_topic, self._on_state, self.setup.options,
                                   lambda ns: self.setup.schedule.is_command_tick(ns // self.setup.period_ns))
            if build.command_takes_every_state(sc.plant):   # the measured tool pose of every tick
                self.pose_state_topic = TOPICS["state_batches"]
                self.create_subscription(CylinderStateBatch, self.pose_state_topic, self._on_batch,
                                         qos(best_effort=self.setup.options.best_effort))
        else:
            self.state_topic = TOPICS["cylinder_states"]
            control_subscription(self, JointState, self.state_topic, self._on_state, self.setup.options)
        self.teleop = sc.command.mode == "teleop"
        if self.teleop:
            self.create_subscription(TwistStamped, TOPICS["cmd_vel"], self._on_twist, qos(10))
        from std_msgs.msg import Bool

        self.estop = False
        self._last_meas = None
        self._sim_t = 0.0
        self.create_subscription(Bool, TOPICS["estop"], self._on_estop, qos(10))
        self.initialised = False
        self.done = False
        self._t0_wall = None
        if not self.setup.lockstep:
            self.create_timer(1.0 / sc.rates.command, self._realtime_tick)
        self.goals = None   # trajectory mode: action server and JointTrajectory input (ehm.nodes.goals)
        if sc.command.mode == "trajectory":
            from ehm.nodes.goals import GoalInterface

            self.goals = GoalInterface(self, self.layer, self._command_time, self.setup.lockstep,
                                       1.0 / sc.rates.command)
        self.get_logger().info(f"command layer: mode '{sc.command.mode}' for {self.names}")

    def _now(self) -> float:
        """Run time [s]: sim time in lockstep (from the last state), wall time since start otherwise."""
        if self._t0_wall is None:
            self._t0_wall = time.monotonic()
        return time.monotonic() - self._t0_wall

    def _command_time(self) -> tuple[float, int]:
        """(t [s], stamp [ns]) of now for goal inputs: the last command tick (lockstep), the run clock."""
        if self.setup.lockstep:
            return self._sim_t, round(self._sim_t * 1e9)
        return self._now(), self.get_clock().now().nanoseconds

    def _on_estop(self, msg):
        self.estop = bool(msg.data)

    def _estop_transition(self, t: float, meas) -> None:
        """Pause the setpoint source (hold the measured positions) while engaged; resume on release."""
        if self.estop and not self.layer.paused:
            self.layer.pause(t, meas)
            self.get_logger().warn("e-stop: holding the measured positions")
        elif not self.estop and self.layer.paused:
            self.layer.resume(t, meas)
            self.get_logger().info("e-stop released: command source resumes")

    def _on_twist(self, msg):
        vals = (msg.twist.linear.x, msg.twist.linear.z, msg.twist.angular.y)
        if not all(math.isfinite(v) for v in vals):
            self.get_logger().error(f"rejected cmd_vel with non-finite values {vals}", throttle_duration_sec=1.0)
            return
        try:
            t = self._now() if not self.setup.lockstep else self._sim_t
            self.layer.source.command(self.layer.source_time(t), *vals)
        except ValueError as exc:
            self.get_logger().error(f"rejected cmd_vel: {exc}", throttle_duration_sec=1.0)

    def _on_state(self, msg):
        try:
            meas = measurement_from_msgs(self.names, msg, None)
        except ValueError as exc:
            self.get_logger().error(f"invalid cylinder state: {exc}", throttle_duration_sec=1.0)
            return
        ns = time_to_ns(msg.header.stamp)
        if self.pose_state_topic is None:
            self._publish_pose(ns, meas)
        self._on_measurement(ns, meas)

    def _on_batch(self, msg):
        try:
            samples = batch_measurements(self.names, msg)
        except ValueError as exc:
            self.get_logger().error(f"invalid cylinder state batch: {exc}", throttle_duration_sec=1.0)
            return
        for ns, meas in samples:
            self._publish_pose(ns, meas)

    def _publish_pose(self, ns: int, meas) -> None:
        """The measured tool pose (FK of ``meas``) stamped ``ns``, where there is a tool."""
        pose = self.layer.measured_pose(meas)
        if pose is not None:
            self.pub_measured.publish(pose_msg(ns, pose.x, pose.z, pose.pitch))

    def _on_measurement(self, ns: int, meas):
        """A measured state stamped ``ns`` for the command layer: it acts on command ticks (lockstep)."""
        if not self.initialised:
            self.layer.reset(meas)
            self.initialised = True
        self._last_meas = meas
        if not self.setup.lockstep:
            if self.goals is not None:   # real time: every state is monitored
                self.goals.observe(self._now(), meas)
            return
        k = ns // self.setup.period_ns
        if self.setup.schedule.is_command_tick(k) and k < self.setup.n_ticks:
            t = tick_time(k, self.setup.period_ns)
            self._sim_t = t
            self._estop_transition(t, meas)
            if self.goals is not None:   # lockstep: the command tick's state, as the offline loop
                self.goals.observe(t, meas)
            self._publish(ns, self.layer.tick(t))
            if self.goals is not None:
                self.goals.settle()

    def _publish(self, ns: int, sp) -> None:
        self.pub_sp.publish(joint_state_msg(ns, self.names, sp.position, sp.velocity))
        if sp.pose is not None:
            self.pub_desired.publish(pose_msg(ns, sp.pose.x, sp.pose.z, sp.pose.pitch))
        if not sp.valid:
            self.get_logger().warn(f"setpoint limited: {sp.message}", throttle_duration_sec=2.0)

    def _realtime_tick(self):
        if not self.initialised:
            return
        t = self._now()
        self._estop_transition(t, self._last_meas)
        self._publish(self.get_clock().now().nanoseconds, self.layer.tick(t))
        if self.goals is not None:
            self.goals.settle()


def main(argv=None) -> int:
    return run_node(CommandNode, argv)


if __name__ == "__main__":
    sys.exit(main())
