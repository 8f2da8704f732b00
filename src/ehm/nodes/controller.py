"""Controller node: /ehm/planned + /ehm/cylinder_states + /ehm/hydraulics in, /ehm/valve_commands and
/ehm/controller_state out, at the control rate. The controller kind (arc | drc | lightweight |
open_loop | pid) and its gains come from the scenario's ``controller`` section. A controller whose law
reads no pressures (``reads_pressures`` False: open_loop, pid, lightweight without pressure feedback) does not subscribe to
/ehm/hydraulics and does not wait for it: one delivery fewer on the 1 kHz chain.

Between planner samples the latest sample is propagated with its own ẋ_p, ẍ_p (ControlLayer).
Lockstep: tick k is processed when the state (and hydraulics) stamped t_k and, on planner ticks, the plan
stamped t_k have arrived (the schedule's controller layer); a plan that does not come within
``node.lockstep_timeout`` (wall) is skipped. The safety behaviour is :meth:`ehm.sim.layers.ControlLayer.step`:
a plan older than ``node.input_timeout`` [s] or invalid feedback → valves neutral and an error log;
/ehm/estop true → valves neutral every tick, the controller's state frozen. The tank pressure comes with
/ehm/hydraulics (no machine file is read here).
Real time: :class:`ehm.nodes.wallclock.ControllerWallClock` (newest-sample inputs, a command per state).
A managed node (:mod:`ehm.nodes.managed`): not active → valves neutral as on an e-stop.
"""

from __future__ import annotations

import sys

from ehm.nodes.convert import ControllerMessages, measurement_from_msgs, planned_from_msg
from ehm.nodes.managed import ManagedLayerNode
from ehm.nodes.process import run_node
from ehm.nodes.wallclock import ControllerWallClock
from ehm.realtime.plan_gate import PlanGate
from ehm.signals import Reference
from ehm.sim import build
from ehm.sim.layers import ControlLayer


class ControllerNode(ControllerWallClock, ManagedLayerNode):
    layer_name = "controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        sc = self.scenario
        self.kind = sc.controller.kind
        with build.section("controller"):
            self.layer = ControlLayer(build.build_controller(sc), self.names)
        self.mode = self.layer.mode
        self.reads_hydraulics = self.schedule.reads_pressures
        from ehm.sim.truth import TrueParameters

        self.truth = TrueParameters(sc)   # for /ehm/controller_state only; the law never reads it
        self.dt = self.setup.period_ns / 1e9
        self.pub_cmd = self.publisher("valve_commands")
        self.pub_state = self.publisher("controller_state")
        self._messages = ControllerMessages(self.kind, self.names)
        self.subscribe_input("state", on_value=self._realtime_tick)
        if self.reads_hydraulics:
            self.subscribe_input("hyd", on_value=self._realtime_hyd)
        self._acted_ns = None   # real time: stamp of the last state acted on
        self.subscribe_input("plan", lambda m: planned_from_msg(self.names, m), "rejected planned sample",
                             on_value=self._realtime_plan)
        self._plans = PlanGate()   # real time: the plans not yet in force
        self._log_invalid, self._log_stale = self.throttled("error", 1.0), self.throttled("error", 1.0)
        self._log_no_plan = self.throttled("info", float("inf"))
        from ehm.nodes.safety import StepTally

        self.tally = StepTally()   # /diagnostics: neutral ticks by reason, saturation share
        self.start_watchdog()
        self.get_logger().info(f"controller '{self.kind}' ({self.mode} mode) for {self.names}")

    def diagnostic_values(self) -> dict:
        return {"controller": self.kind, **self.tally.values()}

    @property
    def finished(self) -> bool:
        return self.ticker is not None and self.ticker.finished

    @property
    def initialised(self) -> bool:
        return self.layer.initialised

    def reject_marks_tick(self, name: str) -> bool:
        return False   # a rejected plan leaves the tick waiting for a valid one (or the timeout)

    def act(self, k: int, inputs: dict) -> None:
        t = self.schedule.time(k)
        if inputs.get("plan") is not None:
            self.layer.set_plan(t, inputs["plan"])
        self._control(self.stamp(k), t, inputs["state"], inputs.get("hyd"))

    def _control(self, ns: int, t: float, js, hs) -> None:
        meas, error = None, ""
        try:
            meas = measurement_from_msgs(self.names, js, hs)
        except ValueError as exc:
            error = str(exc)
        step = self.layer.step(t, meas, self.dt, self.estop, self.options.input_timeout, error)
        self.pub_cmd.publish(self._messages.valve_command(ns, step.output))   # first: the actuation waits for it
        self.tally.add(step)
        if step.neutral == "invalid feedback":
            self._log_invalid(lambda: f"invalid feedback: {step.detail}: valves neutral")
        elif step.neutral == "no plan":
            self._log_no_plan(lambda: f"{step.detail}: valves neutral")
        elif step.neutral == "plan stale":
            self._log_stale(lambda: f"{step.detail}: valves neutral")
        self.pub_state.publish(self._messages.controller_state(ns, step.reference, step.output, self.truth.at(t)))



def main(argv=None) -> int:
    return run_node(ControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["ControllerNode", "Reference"]
