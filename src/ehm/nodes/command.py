"""Command node: setpoints (x_d, ẋ_d) on /ehm/setpoints at the command rate, the desired tool pose on
/ehm/end_effector/desired, the measured one (FK) on /ehm/end_effector/measured. Mode (scenario ``command``):
``profile`` (the rig's 1-D trajectory), ``task`` (a tool path through the IK) or ``teleop`` (/ehm/cmd_vel:
linear.x, linear.z [m/s], angular.y [rad/s] integrated into a tool pose, clipped to speed limits and
workspace; silent longer than the teleop timeout → hold; NaN/inf twists rejected with a logged error).
/ehm/estop: hold the measured positions, resume where stopped (``CommandLayer.set_estop``). Lockstep:
acts on the states of command ticks (/ehm/cylinder_states/planner_rate, deserialised at those ticks only;
an invalid one skips its tick); the arm's measured pose of every tick from /ehm/cylinder_states/batch.
Real time: :class:`ehm.nodes.wallclock.CommandWallClock`. See docs/design.md.
"""

from __future__ import annotations

import sys

from ehm.nodes.adapter import LayerNode
from ehm.nodes.convert import batch_measurements, joint_state_msg, measurement_from_msgs, pose_msg
from ehm.nodes.process import run_node
from ehm.nodes.wallclock import CommandWallClock
from ehm.nodes.wiring import twist_from_msg
from ehm.sim import build
from ehm.sim.layers import CommandLayer


class CommandNode(CommandWallClock, LayerNode):
    layer_name = "command"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        sc = self.scenario
        with build.section("plant"):
            kin = build.build_kinematics(sc.plant)
        with build.section("command"):
            self.layer = CommandLayer(build.build_source(sc, kin), kin)
        self.pub_sp, self.pub_desired, self.pub_measured = (self.publisher(p) for p in self.spec.outputs)
        self.state_topic = self.subscribe_input("state", lambda m: measurement_from_msgs(self.names, m, None),
                                                "invalid cylinder state", on_value=self._on_state, decimate=True)
        #: where the measured states for the tool pose come from, if not from ``state_topic``
        self.pose_state_topic = self.topic("state_batches") if "state_batches" in self.spec.listens else None
        if self.pose_state_topic:
            self.subscribe("state_batches", self._on_batch)
        if "cmd_vel" in self.spec.listens:
            self.subscribe("cmd_vel", self._on_twist)
        self._t0_wall, self._sim_t, self._last_meas, self.initialised = None, 0.0, None, False
        if not self.lockstep:
            self.create_timer(1.0 / sc.rates.command, self._realtime_tick)
        self.goals = None   # trajectory mode: action server and JointTrajectory input (ehm.nodes.goals)
        if sc.command.mode == "trajectory":
            from ehm.nodes.goals import GoalInterface

            self.goals = GoalInterface(self, self.layer, self._command_time, self.lockstep, 1.0 / sc.rates.command)
        self.get_logger().info(f"command layer: mode '{sc.command.mode}' for {self.names}")

    def _command_time(self) -> tuple[float, int]:
        """(t [s], stamp [ns]) of now for goal inputs: the last command tick (lockstep), the run clock."""
        if self.lockstep:
            return self._sim_t, round(self._sim_t * 1e9)
        return self._now(), self.get_clock().now().nanoseconds

    def _estop_transition(self, t: float, meas) -> None:
        change = self.layer.set_estop(t, meas, self.estop)
        if change:
            self.get_logger().warn("e-stop: holding the measured positions" if change == "engaged" else
                                   "e-stop released: command source resumes")

    def _on_twist(self, msg):
        try:
            self.layer.source.command(self.layer.source_time(self._now()), *twist_from_msg(msg))
        except ValueError as exc:
            self.get_logger().error(f"rejected cmd_vel: {exc}", throttle_duration_sec=1.0)

    def _measured(self, ns: int, meas) -> None:
        """A valid measured state: initialise the layer from the first; the measured pose where no batches."""
        if self.pose_state_topic is None:
            self._publish_pose(ns, meas)
        if not self.initialised:
            self.layer.reset(meas)
            self.initialised = True
        self._last_meas = meas

    def _on_batch(self, msg):
        try:
            for ns, meas in batch_measurements(self.names, msg):
                self._publish_pose(ns, meas)
        except ValueError as exc:
            self.get_logger().error(f"invalid cylinder state batch: {exc}", throttle_duration_sec=1.0)

    def _publish_pose(self, ns: int, meas) -> None:
        if (pose := self.layer.measured_pose(meas)) is not None:
            self.pub_measured.publish(pose_msg(ns, pose.x, pose.z, pose.pitch))

    def act(self, k: int, inputs: dict) -> None:
        """Lockstep command tick k: its setpoint from the state of the tick (an invalid one skips it)."""
        if (meas := inputs["state"]) is None:
            return
        self._measured(self.stamp(k), meas)
        self._sim_t = t = self.schedule.time(k)
        self._estop_transition(t, meas)
        if self.goals is not None:   # lockstep: the command tick's state, as the offline loop
            self.goals.observe(t, meas)
        self._publish(self.stamp(k), self.layer.tick(t))
        if self.goals is not None:
            self.goals.settle()

    def _publish(self, ns: int, sp) -> None:
        self.pub_sp.publish(joint_state_msg(ns, self.names, sp.position, sp.velocity))
        if sp.pose is not None:
            self.pub_desired.publish(pose_msg(ns, sp.pose.x, sp.pose.z, sp.pose.pitch))
        if not sp.valid:
            self.get_logger().warn(f"setpoint limited: {sp.message}", throttle_duration_sec=2.0)



def main(argv=None) -> int:
    return run_node(CommandNode, argv)


if __name__ == "__main__":
    sys.exit(main())
