"""Actuation node: owns the simulated plant; /ehm/valve_commands in; the measured states out
(:class:`ehm.nodes.adapter.MeasurementPublisher`: /ehm/cylinder_states, /ehm/hydraulics, the planner-rate
states, in lockstep the state batches and /clock). Lockstep: the node owns time; once the graph is up
(``node.wait_for``, from the schedule) it publishes the state of tick k and advances the plant to k+1 when
the command stamped t_k has arrived; a command missing for ``node.lockstep_timeout`` (wall: a dead
controller) → neutral valves, the run goes on. Real time: :class:`ehm.nodes.wallclock.ActuationWallClock`.
Bad commands (names, length, NaN/inf, mode) are rejected with a logged error and count as none.
/ehm/estop → neutral from the next period on. A managed node (:mod:`ehm.nodes.managed`): not active →
neutral whatever arrives; the run does not start before it is active.
"""

from __future__ import annotations

import sys

import numpy as np

from ehm.nodes import PROGRESS_PREFIX
from ehm.nodes.adapter import MeasurementPublisher, StartGate
from ehm.nodes.managed import ManagedLayerNode
from ehm.nodes.process import run_node
from ehm.nodes.wallclock import ActuationWallClock
from ehm.nodes.wiring import valve_from_msg
from ehm.sim import build

#: Sim time [s] between two progress lines (read by the runner's display and fault-injection hooks).
PROGRESS_PERIOD = 0.1
#: Ticks advanced per watchdog call (every 20 ms wall) once the controller is presumed dead (lockstep).
DEAD_BATCH = 10


class ActuationNode(ActuationWallClock, ManagedLayerNode):
    layer_name = "actuation"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        with build.section("plant"):
            self.plant = build.build_plant(self.scenario.plant)
        self.mode, self.neutral = self.plant.command_mode, np.zeros(len(self.names))
        self.dt, self.k = self.setup.period_ns / 1e9, 0
        self.out = MeasurementPublisher(self, *build.cylinder_areas(self.plant))
        self.subscribe_input("command", lambda m: valve_from_msg(self.names, self.mode, m), "rejected valve command",
                             on_value=self._on_command)
        self.done = self.finished = False
        #: realtime: (command, its stamp [ns] = its state's, arrival [ns]); the period clock and record
        self.exit_code, self._last_cmd, self.clock, self.periods = 0, None, None, None
        self._log_lost = self.throttled("warn", 2.0)
        self._progress_every = max(1, int(round(PROGRESS_PERIOD / self.dt)))
        # start once the graph is up, in both modes (lockstep: the first state; real time: the period clock)
        self.gate = StartGate(self, self._publish_state if self.lockstep else self._start_realtime)
        if self.lockstep:
            self.ticker.max_ticks = DEAD_BATCH
            self.create_timer(0.02, self._lockstep_watch)
        else:   # real time: a wall timer wakes the period steps, until a spin loop of its own takes over
            self._period_timer = self.create_timer(self.dt, self._on_period_timer)
        self.get_logger().info(f"actuation: {self.scenario.plant.kind} plant {self.names}, mode {self.scenario.mode}, "
                               f"{self.setup.n_ticks} ticks of {self.dt * 1e3:.3g} ms")

    _errors = property(lambda self: self.errors)   # rejected commands (the name the tests know)
    rt_skipped = 0.0   # real time: plant time [s] not simulated to catch up with the wall clock

    def diagnostic_values(self) -> dict:
        return {"tick": str(self.k), "plant_time_s": f"{self.k * self.dt:.3f}",
                "realtime_skipped_s": f"{self.rt_skipped:.3f}"}

    def stamp(self, k: int) -> int:
        """t_k [ns]: k periods in lockstep, the period clock's t_k in real time."""
        return super().stamp(k) if self.lockstep else self.clock.stamp(k)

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



def main(argv=None) -> int:
    return run_node(ActuationNode, argv)


if __name__ == "__main__":
    sys.exit(main())
