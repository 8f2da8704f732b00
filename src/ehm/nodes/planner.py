"""Planner node: /ehm/setpoints (20 Hz) → /ehm/planned (100 Hz), the nonlinear-filter planner with the
bounds from the scenario's ``planner`` section; each CylinderTrajectory carries the bounds in force.

Activation without a jump: the planner is reset from the first measured state (/ehm/cylinder_states).
Setpoints with NaN/inf, a wrong length or unknown/missing names are rejected with a logged error; the
last valid target stays. /ehm/estop true → the planner is frozen at the measured state (at rest) and
publishes that; after the release it plans from there to the next setpoint. Lockstep: planner tick k is processed when the state stamped t_k and, on
command ticks, the setpoint stamped t_k have arrived (a setpoint missing for ``node.lockstep_timeout``
wall seconds → the last target is kept). With ``planner.bounds: machine`` the node also takes /ehm/hydraulics
(lockstep: the planner ticks' messages, waited for like the state) and hands each planner tick's state to
the planner, which recomputes its bounds from it; the parameters ``limits.speed_scale`` and
``limits.speed_cap`` set a live operator limit (validated: a bad value is refused with an error log).
"""

from __future__ import annotations

import sys

import numpy as np
from rclpy.node import Node

from ehm.command import Setpoint
from ehm.nodes.common import (TOPICS, control_publisher, control_subscription, finite_array, measurement_from_msgs, node_config,
                              node_kwargs, planned_msg, qos, reorder, run_node, time_to_ns)
from ehm.nodes.graph import node_setup
from ehm.nodes.lockstep import TickInputs
from ehm.sim import build
from ehm.sim.layers import PlanningLayer, tick_time


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("planner", **node_kwargs(**kwargs))
        self.setup = node_setup(node_config(self))
        sc = self.setup.scenario
        self.executor_kind = self.setup.options.executor
        self.names = tuple(sc.names)
        with build.section("plant"):
            plant = build.build_plant(sc.plant)   # for the cylinders' areas and strokes only
        head, rod = build.cylinder_areas(plant)
        with build.section("planner"):
            self.layer = PlanningLayer(build.build_planner(sc, head, rod), self.names, sc.command.reference_hold,
                                       1.0 / sc.rates.command, build.strokes(plant))
        from ehm_msgs.msg import CylinderTrajectory
        from sensor_msgs.msg import JointState

        self.pub = control_publisher(self, CylinderTrajectory, TOPICS["planned"], self.setup.options)
        #: where the measured states come from: in lockstep only planner ticks' states are used, and the
        #: actuation node publishes just those on a topic of their own
        self.state_topic = TOPICS["planner_rate_states"] if self.setup.lockstep else TOPICS["cylinder_states"]
        control_subscription(self, JointState, self.state_topic, self._on_state, self.setup.options)
        self.create_subscription(JointState, TOPICS["setpoints"], self._on_setpoint, qos())
        from std_msgs.msg import Bool

        self.estop = False
        self._latest_state = None
        self.create_subscription(Bool, TOPICS["estop"], self._on_estop, qos(10))
        self._latest_hyd = None
        if self.layer.observes:   # bounds: machine — the hydraulic state of every planner tick, live limits
            self._init_machine_bounds()
        self.inputs = TickInputs()
        self.k = 0
        self.initialised = False
        self.finished = False
        self._latest_sp = None
        self.errors = 0
        if self.setup.lockstep:
            self.create_timer(0.02, self._watch)
        else:
            self.create_timer(1.0 / sc.rates.planner, self._realtime_tick)
        self.get_logger().info(f"planner for {self.names} at {sc.rates.planner:g} Hz")

    # -- machine-derived bounds (issue 15): /ehm/hydraulics in, live limit parameters ----------------------
    def _init_machine_bounds(self):
        from ehm_msgs.msg import HydraulicState
        from rcl_interfaces.msg import SetParametersResult

        from ehm.nodes.common import decimated_subscription
        from ehm.planning.constrained import updated_operator_limit

        every = self.setup.schedule.planner_every * self.setup.period_ns
        accept = (lambda ns: ns % every == 0) if self.setup.lockstep else (lambda ns: True)
        decimated_subscription(self, HydraulicState, TOPICS["hydraulics"], self._on_hyd, self.setup.options, accept)
        n = len(self.names)
        for name, default in (("limits.speed_scale", 1.0), ("limits.speed_cap", [float("inf")] * n)):
            if not self.has_parameter(name):
                self.declare_parameter(name, default)
        planner = self.layer.planner

        def on_set(params):
            changes = {p.name: p.value for p in params if p.name.startswith("limits.")}
            if not changes:
                return SetParametersResult(successful=True)
            try:
                limit = updated_operator_limit(planner.operator_limit, n, changes)
            except ValueError as exc:
                self.errors += 1
                self.get_logger().error(str(exc))
                return SetParametersResult(successful=False, reason=str(exc))
            planner.set_operator_limit(limit)
            self.get_logger().info(f"live limit in force from the next planner tick: {limit}")
            return SetParametersResult(successful=True)

        initial = {k: self.get_parameter(k).value for k in ("limits.speed_scale", "limits.speed_cap")}
        planner.set_operator_limit(updated_operator_limit(planner.operator_limit, n, initial))
        self.add_on_set_parameters_callback(on_set)

    def _on_hyd(self, msg):
        if self.setup.lockstep:
            self.inputs.put("hyd", self._k(msg), msg)
            self._try()
        else:
            self._latest_hyd = msg

    def _observe(self, js, hs) -> None:
        if hs is None or js is None:
            return
        try:
            err = self.layer.observe(measurement_from_msgs(self.names, js, hs), float(hs.tipping_moment))
        except ValueError as exc:
            err = f"hydraulic state rejected, the last one stays in force: {exc}"
        if err:
            self.errors += 1
            self.get_logger().error(err, throttle_duration_sec=1.0)

    def _on_estop(self, msg):
        self.estop = bool(msg.data)

    def _set_setpoint(self, t: float, sp) -> None:
        clipped = self.layer.set_setpoint(t, sp)
        if clipped:
            self.errors += 1
            self.get_logger().error(clipped, throttle_duration_sec=1.0)

    def _plan(self, t: float, js):
        """The sample of this planner tick: frozen at the measured state while the e-stop is engaged."""
        if self.estop and js is not None:
            try:
                return self.layer.freeze(measurement_from_msgs(self.names, js, None))
            except ValueError as exc:
                self.get_logger().error(f"e-stop: cannot freeze at the measured state: {exc}",
                                        throttle_duration_sec=1.0)
        return self.layer.tick(t)

    def _k(self, msg) -> int:
        return time_to_ns(msg.header.stamp) // self.setup.period_ns

    def _parse_setpoint(self, msg) -> Setpoint | None:
        try:
            idx = reorder(msg.name, self.names, "setpoints")
            x = finite_array(msg.position, len(self.names), "setpoints.position")[idx]
            v = (finite_array(msg.velocity, len(self.names), "setpoints.velocity")[idx]
                 if len(msg.velocity) else np.zeros(len(self.names)))
            return Setpoint(self.names, x, v)
        except ValueError as exc:
            self.errors += 1
            self.get_logger().error(f"rejected setpoint (last valid target kept): {exc}",
                                    throttle_duration_sec=1.0)
            return None

    def _on_state(self, msg):
        if self.setup.lockstep:
            k = self._k(msg)
            if self.setup.schedule.is_planner_tick(k):
                self.inputs.put("state", k, msg)
                self._try()
        else:
            self._latest_state = msg
            if not self.initialised:
                self._initialise(msg)

    def _on_setpoint(self, msg):
        sp = self._parse_setpoint(msg)
        if self.setup.lockstep:
            self.inputs.put("setpoint", self._k(msg), sp)   # None = rejected: keep the last target
            self._try()
        elif sp is not None:
            self._latest_sp = sp

    def _initialise(self, js) -> bool:
        try:
            meas = measurement_from_msgs(self.names, js, None)
        except ValueError as exc:
            self.get_logger().error(f"cannot initialise from the measured state: {exc}", throttle_duration_sec=1.0)
            return False
        self.layer.reset(meas)
        self.initialised = True
        return True

    # -- lockstep ---------------------------------------------------------------------------------------
    def _needs(self, k):
        keys = ["state", "hyd"] if self.layer.observes else ["state"]
        return keys + ["setpoint"] if self.setup.schedule.is_command_tick(k) else keys

    def _try(self, force: bool = False):
        while not self.finished:
            k = self.k
            missing = self.inputs.missing(k, self._needs(k))
            if missing and not (force and missing == ["setpoint"]):
                return
            t = tick_time(k, self.setup.period_ns)
            if not self.initialised and not self._initialise(self.inputs.get("state", k)):
                # no valid measured state to start from: publish nothing for this tick, retry on the next
                self.inputs.drop_before(k + 1)
                self.k += self.setup.schedule.planner_every
                self.inputs.start_wait()
                continue
            sp = self.inputs.get("setpoint", k)
            if sp is not None:
                self._set_setpoint(t, sp)
            if self.layer.observes:
                self._observe(self.inputs.get("state", k), self.inputs.get("hyd", k))
            self.pub.publish(planned_msg(k * self.setup.period_ns, self.names,
                                         self._plan(t, self.inputs.get("state", k))))
            self.inputs.drop_before(k + 1)
            self.k += self.setup.schedule.planner_every
            self.inputs.start_wait()
            force = False
            if self.k >= self.setup.n_ticks:
                self.finished = True

    def _watch(self):
        if self.inputs.waiting_since() > self.setup.options.lockstep_timeout and self.inputs.has("state", self.k):
            self.get_logger().error(f"no setpoint for tick {self.k}: keeping the last target (command node "
                                    "presumed dead, not waiting for it again until it is back)",
                                    throttle_duration_sec=1.0)
            self.inputs.dead.add("setpoint")
            self._try(force=True)

    # -- realtime ---------------------------------------------------------------------------------------
    def _realtime_tick(self):
        if not self.initialised:
            return
        ns = self.get_clock().now().nanoseconds
        t = ns / 1e9
        if self._latest_sp is not None:
            self._set_setpoint(t, self._latest_sp)
            self._latest_sp = None
        if self.layer.observes:
            self._observe(self._latest_state, self._latest_hyd)
        self.pub.publish(planned_msg(ns, self.names, self._plan(t, self._latest_state)))


def main(argv=None) -> int:
    return run_node(PlannerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
