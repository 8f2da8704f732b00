"""Command node: the command layer. Publishes cylinder setpoints (x_d, ẋ_d) on /ehm/setpoints at the
command rate (20 Hz), the desired tool pose on /ehm/end_effector/desired and the measured one (FK of the
measured states) on /ehm/end_effector/measured. Mode from the scenario's ``command`` section: ``profile``
(1-D trajectory of the rig), ``task`` (task-space path of the tool point through the IK) or ``teleop``
(/ehm/cmd_vel TwistStamped: linear.x, linear.z [m/s], angular.y [rad/s] integrated into a desired tool
pose, clipped to the speed limits and the workspace; no command for longer than the teleop timeout →
hold; NaN/inf twists are rejected with a logged error).

/ehm/estop true → hold the measured positions (the source's clock stops); on release the source resumes
where it stopped (teleop: from the measured pose): ``CommandLayer.pause/resume``. Lockstep (the schedule's
command layer): the node acts on the states stamped at command ticks, from
/ehm/cylinder_states/planner_rate (deserialised at command ticks only); an invalid state skips its tick.
Where it publishes the measured tool pose of every tick (the arm) it takes those states from the batches
on /ehm/cylinder_states/batch. Realtime: every state from /ehm/cylinder_states, a timer at the command rate.
"""

from __future__ import annotations

import math
import sys
import time

from ehm.nodes.adapter import LayerNode
from ehm.nodes.convert import batch_measurements, joint_state_msg, measurement_from_msgs, pose_msg
from ehm.nodes.process import run_node
from ehm.nodes.topics import TOPICS
from ehm.sim import build
from ehm.sim.layers import CommandLayer


class CommandNode(LayerNode):
    layer_name = "command"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        sc = self.scenario
        with build.section("plant"):
            kin = build.build_kinematics(sc.plant)
        with build.section("command"):
            self.layer = CommandLayer(build.build_source(sc, kin), kin)
        self.pub_sp, self.pub_desired, self.pub_measured = (self.publisher(p) for p in self.spec.outputs)
        self.state_topic = self.subscribe_input("state", lambda m: (m, measurement_from_msgs(self.names, m, None)),
                                                "invalid cylinder state", on_value=self._on_state, decimate=True)
        #: where the measured states for the tool pose come from, if not from ``state_topic``
        self.pose_state_topic = None
        if "state_batches" in self.spec.listens:
            self.pose_state_topic = TOPICS["state_batches"]
            self.subscribe("state_batches", self._on_batch)
        if "cmd_vel" in self.spec.listens:
            self.subscribe("cmd_vel", self._on_twist)
        self._t0_wall = None
        self._sim_t, self._last_meas = 0.0, None
        self.initialised = False
        if not self.lockstep:
            self.create_timer(1.0 / sc.rates.command, self._realtime_tick)
        self.get_logger().info(f"command layer: mode '{sc.command.mode}' for {self.names}")

    def _now(self) -> float:
        """Run time [s]: sim time in lockstep (of the last command tick), wall time since start otherwise."""
        if not self.lockstep:
            if self._t0_wall is None:
                self._t0_wall = time.monotonic()
            return time.monotonic() - self._t0_wall
        return self._sim_t

    def _estop_transition(self, t: float, meas) -> None:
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
            self.layer.source.command(self.layer.source_time(self._now()), *vals)
        except ValueError as exc:
            self.get_logger().error(f"rejected cmd_vel: {exc}", throttle_duration_sec=1.0)

    def _measured(self, ns: int, js, meas) -> None:
        """A valid measured state: initialise the layer from the first; the measured pose where no batches."""
        if self.pose_state_topic is None:
            self._publish_pose(ns, meas)
        if not self.initialised:
            self.layer.reset(meas)
            self.initialised = True
        self._last_meas = meas

    def _on_batch(self, msg):
        try:
            samples = batch_measurements(self.names, msg)
        except ValueError as exc:
            self.get_logger().error(f"invalid cylinder state batch: {exc}", throttle_duration_sec=1.0)
            return
        for ns, meas in samples:
            self._publish_pose(ns, meas)

    def _publish_pose(self, ns: int, meas) -> None:
        pose = self.layer.measured_pose(meas)
        if pose is not None:
            self.pub_measured.publish(pose_msg(ns, pose.x, pose.z, pose.pitch))

    def act(self, k: int, inputs: dict) -> None:
        """Lockstep command tick k: its setpoint from the state of the tick (an invalid one skips it)."""
        if inputs["state"] is None:
            return
        js, meas = inputs["state"]
        self._measured(self.stamp(k), js, meas)
        self._sim_t = t = self.schedule.time(k)
        self._estop_transition(t, meas)
        self._publish(self.stamp(k), self.layer.tick(t))

    def _on_state(self, value, msg) -> None:   # real time: every state
        s = msg.header.stamp
        self._measured(int(s.sec) * 1_000_000_000 + int(s.nanosec), *value)

    def _publish(self, ns: int, sp) -> None:
        self.pub_sp.publish(joint_state_msg(ns, self.names, sp.position, sp.velocity))
        if sp.pose is not None:
            self.pub_desired.publish(pose_msg(ns, sp.pose.x, sp.pose.z, sp.pose.pitch))
        if not sp.valid:
            self.get_logger().warn(f"setpoint limited: {sp.message}", throttle_duration_sec=2.0)

    def _realtime_tick(self):
        if self.initialised:
            t = self._now()
            self._estop_transition(t, self._last_meas)
            self._publish(self.get_clock().now().nanoseconds, self.layer.tick(t))


def main(argv=None) -> int:
    return run_node(CommandNode, argv)


if __name__ == "__main__":
    sys.exit(main())
