"""Actuation node: owns the simulated plant; /ehm/valve_commands in; the measured states out
(:class:`ehm.nodes.adapter.MeasurementPublisher`: /ehm/cylinder_states, /ehm/hydraulics, the planner-rate
states, in lockstep the state batches and /clock). Lockstep: the node owns time; once the graph is up
(``node.wait_for``, from the schedule) it publishes the state of tick k and advances the plant to k+1 when
the command stamped t_k has arrived; a command missing for ``node.lockstep_timeout`` (wall: a dead
controller) → neutral valves, the run goes on. Realtime: a wall-clock timer steps the plant with the latest
valid command; one older than ``node.input_timeout`` [s] → neutral. Bad commands (names, length, NaN/inf,
mode) are rejected with a logged error and count as none. /ehm/estop → neutral from the next period on.
A managed node (:mod:`ehm.nodes.managed`): not active → neutral whatever arrives; in lockstep the run does
not start before it is active.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ehm.nodes import PROGRESS_PREFIX
from ehm.nodes.adapter import MeasurementPublisher, StartGate
from ehm.nodes.managed import ManagedLayerNode
from ehm.nodes.process import run_node
from ehm.nodes.wiring import valve_from_msg
from ehm.sim import build
from ehm.sim.ticking import catch_up

#: Sim time [s] between two progress lines (read by the runner's display and fault-injection hooks).
PROGRESS_PERIOD = 0.1
#: Ticks advanced per watchdog call (every 20 ms wall) once the controller is presumed dead (lockstep).
DEAD_BATCH = 10
#: Most control periods the real-time mode integrates in one timer callback to catch up with the clock.
MAX_CATCH_UP = 5


class ActuationNode(ManagedLayerNode):
    layer_name = "actuation"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        with build.section("plant"):
            self.plant = build.build_plant(self.scenario.plant)
        self.mode, self.neutral = self.plant.command_mode, np.zeros(len(self.names))
        self.dt, self.k = self.setup.period_ns / 1e9, 0
        self.out = MeasurementPublisher(self, *build.cylinder_areas(self.plant))
        self.subscribe_input("command", lambda m: valve_from_msg(self.names, self.mode, m), "rejected valve command",
                             on_value=lambda cmd, _msg: setattr(self, "_last_cmd", (cmd, time.monotonic())))
        self.done = self.finished = False
        self.exit_code, self._last_cmd, self._t0_wall = 0, None, None   # realtime: (command, wall time), start
        self._progress_every = max(1, int(round(PROGRESS_PERIOD / self.dt)))
        self.gate = StartGate(self, self._publish_state)   # lockstep start; end of the run in both modes
        if self.lockstep:
            self.ticker.max_ticks = DEAD_BATCH
            self.create_timer(0.02, self._lockstep_watch)
        else:
            self.create_timer(self.dt, self._realtime_tick)
        self.get_logger().info(f"actuation: {self.scenario.plant.kind} plant {self.names}, mode {self.scenario.mode}, "
                               f"{self.setup.n_ticks} ticks of {self.dt * 1e3:.3g} ms")

    _errors = property(lambda self: self.errors)   # rejected commands (the name the tests know)
    rt_skipped = 0.0   # real time: plant time [s] skipped to catch up with the wall clock

    def diagnostic_values(self) -> dict:
        return {"tick": str(self.k), "plant_time_s": f"{self.k * self.dt:.3f}",
                "realtime_skipped_s": f"{self.rt_skipped:.3f}"}

    def _publish_state(self) -> None:
        tip = self.plant.tipping_moment() if hasattr(self.plant, "tipping_moment") else 0.0
        self.out.publish(self.k, self.stamp(self.k), self.plant.measure(), tip)

    def _advance(self, command: np.ndarray) -> None:
        self.plant.step(self.neutral if self.estop else command, self.dt)   # e-stop: neutral whatever arrives
        self.k += 1
        self._publish_state()
        if self.k % self._progress_every == 0:
            print(f"{PROGRESS_PREFIX}{self.k * self.dt:.3f}", flush=True)
        if self.k >= self.setup.n_ticks:
            self.get_logger().info(f"run complete at t = {self.k * self.dt:.3f} s")
            self.finished = True   # linger so that the last messages reach the recorder, then end
            self._linger = self.create_timer(self.options.settle_time, lambda: self.gate.end(self.out.pubs.values()))

    def act(self, k: int, inputs: dict) -> None:
        self._advance(self.neutral if inputs["command"] is None else inputs["command"])

    def _file(self, name: str, k: int, value) -> None:
        if not self.gate.started or self.finished:
            return
        if k > self.k:
            self.get_logger().error(f"valve command for future tick {k} (now {self.k}) ignored")
            return
        super()._file(name, k, value)

    def on_dead(self, k: int, name: str) -> None:
        self.get_logger().error(f"no valve command for tick {k} within {self.options.lockstep_timeout} s: valves "
                                "neutral; controller presumed dead, the run goes on without waiting for it")

    def _lockstep_watch(self) -> None:
        if not (self.done or self.finished) and self.gate.poll():
            self.ticker.watch()

    def _realtime_tick(self) -> None:
        """Integrate in real time: catch the plant up with the wall clock in whole control periods."""
        now = time.monotonic()
        if self.finished:
            return
        if self._t0_wall is None:
            self._t0_wall = now
            return self._publish_state()
        cmd = self._last_cmd[0] if self._last_cmd and now - self._last_cmd[1] <= self.options.input_timeout \
            else self.neutral
        steps, skipped = catch_up(now - self._t0_wall, self.dt, self.k, MAX_CATCH_UP)
        if skipped:
            self.rt_skipped += skipped
            self.get_logger().warn(f"real time lost: {skipped * 1e3:.0f} ms behind, skipping", throttle_duration_sec=2.0)
            self._t0_wall += skipped
        for _ in range(steps - 1):
            self.plant.step(self.neutral if self.estop else cmd, self.dt)
            self.k += 1
        if steps >= 1:
            self._advance(cmd)


def main(argv=None) -> int:
    return run_node(ActuationNode, argv)


if __name__ == "__main__":
    sys.exit(main())
