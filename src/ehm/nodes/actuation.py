"""Actuation node: owns the simulated plant; /ehm/valve_commands in; /ehm/cylinder_states, /ehm/hydraulics,
/ehm/cylinder_states/planner_rate (the states of planner ticks only), in lockstep
/ehm/cylinder_states/batch (the states since the previous planner tick) and /clock out.

Lockstep (scenario mode ``sim``): the node owns time. It waits until the graph is up (``node.wait_for``,
derived from the schedule by the runner), then publishes the state of tick k and /clock, and advances the
plant to k+1 when the controller's command stamped t_k has arrived. A command missing for longer than
``node.lockstep_timeout`` (wall, e.g. a dead controller) is replaced by a neutral valve command (logged):
the machine goes to its safe state and the run goes on. After the last tick it exits. Realtime (mode
``realtime``): a wall-clock timer at the control rate steps the plant with the latest valid command; a
command older than ``node.input_timeout`` [s] → valves neutral. Bad commands (wrong names/length, NaN/inf,
wrong mode) are rejected with a logged error and count as no command. /ehm/estop true → valves neutral
from the next control period on, whatever the controller sends, until false.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rosgraph_msgs.msg import Clock

from ehm.nodes import PROGRESS_PREFIX
from ehm.nodes.adapter import LayerNode, StartGate
from ehm.nodes.convert import StateBatch, hydraulics_msg, ns_to_time, state_msg
from ehm.nodes.process import run_node
from ehm.nodes.wiring import valve_from_msg
from ehm.sim import build
from ehm.sim.ticking import catch_up

#: Sim time [s] between two progress lines (the runner's progress display and fault-injection hooks read
#: them, so they also set how precisely a hook can act at a given sim time).
PROGRESS_PERIOD = 0.1
#: Ticks advanced per watchdog call (every 20 ms wall) once the controller is presumed dead (lockstep).
DEAD_BATCH = 10
#: Most control periods the real-time mode integrates in one timer callback to catch up with the clock.
MAX_CATCH_UP = 5


class ActuationNode(LayerNode):
    layer_name = "actuation"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        with build.section("plant"):
            self.plant = build.build_plant(self.scenario.plant)
        self.head_area, self.rod_area = build.cylinder_areas(self.plant)
        self.mode, self.neutral = self.plant.command_mode, np.zeros(len(self.names))
        self.dt, self.k = self.setup.period_ns / 1e9, 0
        self.pubs = {p: self.publisher(p) for p in self.spec.outputs if self.lockstep or p != "state_batches"}
        self._batch = StateBatch(self.names)
        self.subscribe_input("command", lambda m: valve_from_msg(self.names, self.mode, m), "rejected valve command",
                             on_value=self._realtime_command)
        self.done = self.finished = False
        self.exit_code, self._last_cmd, self._t0_wall = 0, None, None   # realtime: (command, wall time), start
        self._progress_every = max(1, int(round(PROGRESS_PERIOD / self.dt)))
        if self.lockstep:
            self.ticker.max_ticks = DEAD_BATCH
            self.gate = StartGate(self, self._publish_state)
            self.create_timer(0.02, self._lockstep_watch)
        else:
            self.create_timer(self.dt, self._realtime_tick)
        self.get_logger().info(f"actuation: {self.scenario.plant.kind} plant {self.names}, mode {self.scenario.mode}, "
                               f"{self.setup.n_ticks} ticks of {self.dt * 1e3:.3g} ms")

    @property
    def _errors(self) -> int:
        return self.errors

    def _publish_state(self) -> None:
        ns, meas = self.stamp(self.k), self.plant.measure()
        js = state_msg(ns, self.names, meas, self.head_area, self.rod_area)
        self.pubs["cylinder_states"].publish(js)   # the controller waits for the state (ARC also for the hydraulics)
        tip = self.plant.tipping_moment() if hasattr(self.plant, "tipping_moment") else 0.0
        self.pubs["hydraulics"].publish(hydraulics_msg(ns, self.names, meas, tip))
        planner_tick = self.schedule.is_planner_tick(self.k)
        if planner_tick:
            self.pubs["planner_rate_states"].publish(js)
        if self.lockstep:
            self.pubs["clock"].publish(Clock(clock=ns_to_time(ns)))
            self._batch.add(ns, js)
            if planner_tick or self.k >= self.setup.n_ticks:
                self.pubs["state_batches"].publish(self._batch.message())
                self._batch.clear()

    def _advance(self, command: np.ndarray) -> None:
        self.plant.step(self.neutral if self.estop else command, self.dt)   # e-stop: neutral whatever arrives
        self.k += 1
        self._publish_state()
        if self.k % self._progress_every == 0:
            print(f"{PROGRESS_PREFIX}{self.k * self.dt:.3f}", flush=True)
        if self.k >= self.setup.n_ticks:
            self.get_logger().info(f"run complete at t = {self.k * self.dt:.3f} s")
            self.finished = True   # linger so that the last messages reach the recorder, then end
            self._linger = self.create_timer(self.options.settle_time, lambda: self.gate.end(self.pubs.values()))

    def act(self, k: int, inputs: dict) -> None:
        cmd = inputs["command"]
        self._advance(self.neutral if cmd is None else cmd)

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
            self.get_logger().warn(f"real time lost: {skipped * 1e3:.0f} ms behind, skipping", throttle_duration_sec=2.0)
            self._t0_wall += skipped
        for _ in range(steps - 1):
            self.plant.step(self.neutral if self.estop else cmd, self.dt)
            self.k += 1
        if steps >= 1:
            self._advance(cmd)

    def _realtime_command(self, cmd, _msg) -> None:
        self._last_cmd = (cmd, time.monotonic())


def main(argv=None) -> int:
    return run_node(ActuationNode, argv)


if __name__ == "__main__":
    sys.exit(main())
