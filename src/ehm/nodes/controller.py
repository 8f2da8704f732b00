"""Controller node: /ehm/planned + /ehm/cylinder_states + /ehm/hydraulics in, /ehm/valve_commands and
/ehm/controller_state out, at the control rate. The controller kind (arc | drc | lightweight |
open_loop | pid) and its gains come from the scenario's ``controller`` section. A controller whose law
reads no pressures (``reads_pressures`` False: lightweight, open_loop, pid) does not subscribe to
/ehm/hydraulics and does not wait for it: one delivery fewer on the 1 kHz chain.

Between planner samples the latest sample is propagated with its own ẋ_p, ẍ_p (ControlLayer).
Lockstep: tick k is processed when the state (and hydraulics) stamped t_k and, on planner ticks, the plan
stamped t_k have arrived; a plan that does not come within ``node.lockstep_timeout`` (wall) is skipped.
A plan older than ``node.input_timeout`` [s] or invalid feedback → valve neutral and an error log; the
controller resumes from the next valid inputs (no state jumps: the reference is the planner's, and the
planner restarts from the measured state). /ehm/estop true → valve neutral every tick, the controller's
state frozen; on release it continues from the planner's frozen (measured, resting) reference.
"""

from __future__ import annotations

import sys

import numpy as np
from rclpy.node import Node

from ehm.nodes.common import (TOPICS, control_publisher, control_subscription, controller_state_msg, measurement_from_msgs, node_config,
                              node_kwargs, planned_from_msg, qos, run_node, time_to_ns, valve_msg)
from ehm.nodes.graph import node_setup
from ehm.nodes.lockstep import TickInputs
from ehm.signals import Reference
from ehm.sim import build
from ehm.sim.layers import ControlLayer, tick_time


class ControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("controller", **node_kwargs(**kwargs))
        self.setup = node_setup(node_config(self))
        sc = self.setup.scenario
        self.executor_kind = self.setup.options.executor
        self.names = tuple(sc.names)
        self.kind = sc.controller.kind
        with build.section("controller"):
            self.layer = ControlLayer(build.build_controller(sc), self.names)
        self.mode = self.layer.controller.mode
        self.reads_hydraulics = build.controller_reads_pressures(self.layer.controller)
        from ehm.sim.truth import TrueParameters

        self.truth = TrueParameters(sc)   # for /ehm/controller_state only; the law never reads it
        self.dt = self.setup.period_ns / 1e9
        tank = build.plant_mapping(sc.plant).get("valve", {}).get("tank_pressure", 0.0) \
            if sc.plant.kind == "cylinder" else 0.0
        self.tank_pressure = float(tank)
        from ehm_msgs.msg import ControllerState, CylinderTrajectory, HydraulicState, ValveCommand
        from sensor_msgs.msg import JointState

        self.pub_cmd = control_publisher(self, ValveCommand, TOPICS["valve_commands"], self.setup.options)
        self.pub_state = self.create_publisher(ControllerState, TOPICS["controller_state"], qos())
        control_subscription(self, JointState, TOPICS["cylinder_states"], self._on_state, self.setup.options)
        if self.reads_hydraulics:
            control_subscription(self, HydraulicState, TOPICS["hydraulics"], self._on_hyd, self.setup.options)
        control_subscription(self, CylinderTrajectory, TOPICS["planned"], self._on_plan, self.setup.options)
        from std_msgs.msg import Bool

        self.estop = False
        self.create_subscription(Bool, TOPICS["estop"], self._on_estop, qos(10))
        self.inputs = TickInputs()
        self.k = 0
        self.initialised = False
        self._latest_hyd = None
        self.finished = False
        if self.setup.lockstep:
            self.create_timer(0.02, self._watch)
        self.get_logger().info(f"controller '{self.kind}' ({self.mode} mode) for {self.names}")

    def _on_estop(self, msg):
        self.estop = bool(msg.data)

    def _k(self, msg) -> int:
        return time_to_ns(msg.header.stamp) // self.setup.period_ns

    # -- inputs -----------------------------------------------------------------------------------------
    def _on_state(self, msg):
        if self.setup.lockstep:
            self.inputs.put("state", self._k(msg), msg)
            self._try()
        else:
            self._realtime_tick(msg)

    def _on_hyd(self, msg):
        if self.setup.lockstep:
            self.inputs.put("hyd", self._k(msg), msg)
            self._try()
        else:
            self._latest_hyd = msg

    def _on_plan(self, msg):
        t = time_to_ns(msg.header.stamp) / 1e9
        try:
            sample = planned_from_msg(self.names, msg)
        except ValueError as exc:
            self.get_logger().error(f"rejected planned sample: {exc}", throttle_duration_sec=1.0)
            return
        if self.setup.lockstep:
            self.inputs.put("plan", self._k(msg), sample)
            self._try()
        else:
            self.layer.set_plan(t, sample)

    # -- lockstep ---------------------------------------------------------------------------------------
    def _needs(self, k: int) -> list[str]:
        keys = ["state", "hyd"] if self.reads_hydraulics else ["state"]
        if self.setup.schedule.is_planner_tick(k):
            keys.append("plan")
        return keys

    def _try(self, force_missing: bool = False):
        while not self.finished:
            k = self.k
            missing = self.inputs.missing(k, self._needs(k))
            if missing and not (force_missing and missing == ["plan"]):
                return
            if missing:
                self.inputs.dead.add("plan")
                self.get_logger().error(f"no plan for tick {k} within {self.setup.options.lockstep_timeout} s: "
                                        "planner presumed dead, not waiting for it again until it is back",
                                        throttle_duration_sec=1.0)
            plan = self.inputs.get("plan", k)
            t = tick_time(k, self.setup.period_ns)
            if plan is not None:
                self.layer.set_plan(t, plan)
            self._control(k, t, self.inputs.get("state", k), self.inputs.get("hyd", k))
            self.inputs.drop_before(k + 1)
            self.k += 1
            self.inputs.start_wait()
            force_missing = False
            if self.k >= self.setup.n_ticks:
                self.finished = True

    def _watch(self):
        if self.inputs.waiting_since() > self.setup.options.lockstep_timeout and \
                self.inputs.has("state", self.k) and (self.inputs.has("hyd", self.k) or not self.reads_hydraulics):
            self._try(force_missing=True)

    # -- the control step (both modes) -----------------------------------------------------------------
    def _control(self, k: int, t: float, js, hs):
        ns = k * self.setup.period_ns if self.setup.lockstep else self.get_clock().now().nanoseconds
        try:
            meas = measurement_from_msgs(self.names, js, hs, self.tank_pressure)
        except ValueError as exc:
            self.get_logger().error(f"invalid feedback: {exc}: valves neutral", throttle_duration_sec=1.0)
            self._publish_neutral(ns)
            return
        if not self.initialised:
            self.layer.reset(meas)
            self.initialised = True
        if self.estop:   # neutral, controller state (θ̂, integrators) frozen until the release
            self._publish_neutral(ns)
            return
        if self.layer.propagator.is_stale(t, self.setup.options.input_timeout):
            if self.layer.propagator.sample is None:
                self.get_logger().info("waiting for the first plan: valves neutral", once=True)
            else:
                self.get_logger().error(f"plan stale at t = {t:.3f} s (age {self.layer.propagator.age(t):.3f} s):"
                                        " valves neutral", throttle_duration_sec=1.0)
            self._publish_neutral(ns)
            return
        ref, out = self.layer.tick(t, meas, self.dt)
        self.pub_cmd.publish(valve_msg(ns, self.names, out.command, out.mode))
        self.pub_state.publish(controller_state_msg(ns, self.kind, self.names, ref, out, self.truth.at(t)))

    def _publish_neutral(self, ns: int):
        """Neutral valve command, and a ControllerState saying so (reference/errors NaN: none in force)."""
        from ehm.signals import ControlOutput

        n = len(self.names)
        zero, nan = np.zeros(n), np.full(n, np.nan)
        self.pub_cmd.publish(valve_msg(ns, self.names, zero, self.mode))
        out = ControlOutput(command=zero, mode=self.mode, saturated=np.zeros(n, dtype=bool), position_error=nan,
                            velocity_error=nan, load_force_estimate=nan)
        self.pub_state.publish(controller_state_msg(ns, self.kind, self.names, Reference(nan, nan, nan), out))

    # -- realtime ---------------------------------------------------------------------------------------
    def _realtime_tick(self, js):
        t = self.get_clock().now().nanoseconds / 1e9
        self._control(0, t, js, self._latest_hyd)


def main(argv=None) -> int:
    return run_node(ControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["ControllerNode", "Reference"]
