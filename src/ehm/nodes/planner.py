"""Planner node: /ehm/setpoints (20 Hz) → /ehm/planned (100 Hz), the nonlinear-filter planner with the
bounds of the scenario's ``planner`` section (each CylinderTrajectory carries the bounds in force), reset
from the first measured state (no jump). Bad setpoints (NaN/inf, length, names) are rejected with a logged
error; the last valid target stays. /ehm/estop → frozen at the measured state, planning from there after
the release. Lockstep: tick k waits for the state stamped t_k and, on command ticks, the setpoint (missing
for ``node.lockstep_timeout`` → last target kept). Areas and strokes come from the resolved scenario (no
plant here). ``planner.bounds: machine``: /ehm/hydraulics too, bounds recomputed from each tick's state;
live operator limit through ``limits.speed_scale`` / ``limits.speed_cap`` (a bad value is refused).
Real time: :class:`ehm.nodes.wallclock.PlannerWallClock`.
"""

from __future__ import annotations

import sys

from ehm.nodes.adapter import LayerNode
from ehm.nodes.convert import measurement_from_msgs, planned_msg
from ehm.nodes.process import run_node
from ehm.nodes.wallclock import PlannerWallClock
from ehm.nodes.wiring import setpoint_from_msg
from ehm.sim import build
from ehm.sim.layers import PlanningLayer


class PlannerNode(PlannerWallClock, LayerNode):
    layer_name = "planner"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        sc = self.scenario
        with build.section("plant"):
            head, rod, stroke = build.geometry_arrays(build.cylinder_geometry(sc.plant))
        with build.section("planner"):
            self.layer = PlanningLayer(build.build_planner(sc, head, rod), self.names, sc.command.reference_hold,
                                       1.0 / sc.rates.command, stroke)
        self.pub = self.publisher("planned")
        self.state_topic = self.subscribe_input("state", on_value=self._first_state)
        self.subscribe_input("setpoint", lambda m: setpoint_from_msg(self.names, m),
                             "rejected setpoint (last valid target kept)")
        if self.layer.observes:   # bounds: machine — the hydraulic state of every planner tick, live limits
            self.subscribe_input("hyd", decimate=True)
            self.live_parameters({"limits.speed_scale": 1.0, "limits.speed_cap": [float("inf")] * len(self.names)},
                                 self._set_limits)
        self.initialised = False
        self.start_watchdog()
        if not self.lockstep:
            self.create_timer(1.0 / sc.rates.planner, self._realtime_tick)
        self.get_logger().info(f"planner for {self.names} at {sc.rates.planner:g} Hz")

    @property
    def finished(self) -> bool:
        return self.ticker is not None and self.ticker.finished

    def _set_limits(self, changes: dict) -> str:
        from ehm.planning.constrained import updated_operator_limit

        planner = self.layer.planner
        planner.set_operator_limit(updated_operator_limit(planner.operator_limit, len(self.names), changes))
        return f"live limit in force from the next planner tick: {planner.operator_limit}"

    def _observe(self, js, hs) -> None:
        """Hand a planner tick's measured state to the planner (its machine-derived bounds)."""
        if not self.layer.observes or hs is None or js is None:
            return
        try:
            err = self.layer.observe(measurement_from_msgs(self.names, js, hs), float(hs.tipping_moment))
        except ValueError as exc:
            err = f"hydraulic state rejected, the last one stays in force: {exc}"
        if err:
            self.errors += 1
            self.get_logger().error(err, throttle_duration_sec=1.0)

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

    def _initialise(self, js) -> bool:
        try:
            meas = measurement_from_msgs(self.names, js, None)
        except ValueError as exc:
            self.get_logger().error(f"cannot initialise from the measured state: {exc}", throttle_duration_sec=1.0)
            return False
        self.layer.reset(meas)
        self.initialised = True
        return True

    def _first_state(self, js, _msg) -> None:
        if not self.initialised:
            self._initialise(js)

    def act(self, k: int, inputs: dict) -> None:
        """Lockstep planner tick k (no valid state to start from yet: nothing published, retried on the next)."""
        t = self.schedule.time(k)
        if not self.initialised and not self._initialise(inputs["state"]):
            return
        if inputs.get("setpoint") is not None:
            self._set_setpoint(t, inputs["setpoint"])
        self._observe(inputs["state"], inputs.get("hyd"))
        self.pub.publish(planned_msg(self.stamp(k), self.names, self._plan(t, inputs["state"])))



def main(argv=None) -> int:
    return run_node(PlannerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
