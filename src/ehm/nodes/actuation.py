"""Actuation node: owns the simulated plant; /ehm/valve_commands in, /ehm/cylinder_states,
/ehm/hydraulics, /ehm/cylinder_states/planner_rate (the states of planner ticks only) and, in lockstep,
/ehm/cylinder_states/batch (on planner ticks and after the last tick: the states since the previous
batch, in one ehm_msgs/CylinderStateBatch) and /clock out.

Lockstep (scenario mode ``sim``): the node owns time. It waits until the graph is up (``node.wait_for``
conditions), then publishes the state of tick k and /clock, and advances the plant to k+1 only when the
controller's command stamped t_k has arrived. A command missing for longer than
``node.lockstep_timeout`` (wall time, e.g. a dead controller) is replaced by a neutral valve command
(logged), so the machine goes to its safe state and the run goes on. After the last tick it exits.

Realtime (mode ``realtime``): a wall-clock timer at the control rate steps the plant with the latest
valid command; a command older than ``node.input_timeout`` [s] → valves neutral.

Bad commands (wrong names/length, NaN/inf, wrong mode) are rejected with a logged error and count as no
command. /ehm/estop (std_msgs/Bool) true → valves neutral from the next control period on, whatever the
controller sends, until false.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ehm.nodes.common import (TOPICS, StateBatch, control_publisher, control_subscription, finite_array, hydraulics_msg,
                              node_config, node_kwargs, ns_to_time, qos, reorder, run_node, state_msg, time_to_ns)
from ehm.nodes.graph import node_setup
from ehm.runner import PROGRESS_PREFIX
from ehm.sim import build

#: Sim time [s] between two progress lines (the runner's progress display and fault-injection hooks
#: read them, so they also set how precisely a hook can act at a given sim time).
PROGRESS_PERIOD = 0.1
#: Longest wait [s] at the end of a run for the subscribers to acknowledge the last messages.
END_ACK_TIMEOUT = 2.0
#: Ticks advanced per watchdog call (every 20 ms wall) once the controller is presumed dead (lockstep).
DEAD_BATCH = 10
#: Most control periods the real-time mode integrates in one timer callback to catch up with the clock
#: (more would hold one command over a long interval: a loop delay that destabilises the arm).
MAX_CATCH_UP = 5


class ActuationNode(Node):
    def __init__(self, **kwargs):
        super().__init__("actuation", **node_kwargs(**kwargs))
        self.setup = node_setup(node_config(self))
        sc = self.setup.scenario
        self.executor_kind = self.setup.options.executor
        with build.section("plant"):
            self.plant = build.build_plant(sc.plant)
        self.names = tuple(self.plant.names)
        self.head_area, self.rod_area = build.cylinder_areas(self.plant)
        self.mode = self.plant.command_mode
        self.neutral = np.zeros(len(self.names))
        self.dt = self.setup.period_ns / 1e9
        self.pub_clock = self.create_publisher(Clock, TOPICS["clock"], qos())
        from ehm_msgs.msg import CylinderStateBatch, HydraulicState, ValveCommand
        from sensor_msgs.msg import JointState

        self.pub_state = control_publisher(self, JointState, TOPICS["cylinder_states"], self.setup.options)
        # the same state on planner ticks only: the planner (and the rig's command node) take it from here
        # in lockstep, so the 1 kHz topic has two readers fewer on the critical path of every tick
        self.pub_state_slow = self.create_publisher(JointState, TOPICS["planner_rate_states"],
                                                    qos(best_effort=self.setup.options.best_effort))
        # lockstep: every state once more, in batches closed on planner ticks, for the readers that need
        # every tick but not at once (the arm's command node), so that they need not wake at the control
        # rate (closing them half a planner period off the planner ticks was measured slower: 2.5x vs 2.7x)
        self._batch = StateBatch(self.names) if self.setup.lockstep else None
        self.pub_batch = self.create_publisher(CylinderStateBatch, TOPICS["state_batches"],
                                               qos(best_effort=self.setup.options.best_effort)) \
            if self.setup.lockstep else None
        self.pub_hyd = control_publisher(self, HydraulicState, TOPICS["hydraulics"], self.setup.options)
        control_subscription(self, ValveCommand, TOPICS["valve_commands"], self._on_command, self.setup.options)
        from std_msgs.msg import Bool

        self.estop = False
        self.create_subscription(Bool, TOPICS["estop"], self._on_estop, qos(10))
        self.k = 0
        self.done = False
        self.finished = False
        self.exit_code = 0
        self.started = False
        self._t_ready = None
        self._t_wait = time.monotonic()
        self._last_cmd = None          # realtime: (command array, wall time)
        self._errors = 0
        self._controller_dead = False
        self._progress_every = max(1, int(round(PROGRESS_PERIOD / self.dt)))
        if self.setup.lockstep:
            self.create_timer(0.02, self._lockstep_watch)
        else:
            self.create_timer(self.dt, self._realtime_tick)
        self.get_logger().info(f"actuation: {sc.plant.kind} plant {self.names}, mode {sc.mode}, "
                               f"{self.setup.n_ticks} ticks of {self.dt * 1e3:.3g} ms")

    # -- helpers ----------------------------------------------------------------------------------------
    def _stamp_ns(self) -> int:
        if self.setup.lockstep:
            return self.k * self.setup.period_ns
        return self.get_clock().now().nanoseconds

    def _publish_state(self) -> None:
        ns = self._stamp_ns()
        meas = self.plant.measure()
        js = state_msg(ns, self.names, meas, self.head_area, self.rod_area)
        self.pub_state.publish(js)    # the controller waits for the state (ARC also for the hydraulics): first
        tip = self.plant.tipping_moment() if hasattr(self.plant, "tipping_moment") else 0.0
        self.pub_hyd.publish(hydraulics_msg(ns, self.names, meas, tip))
        self._t_wait = time.monotonic()
        planner_tick = self.setup.schedule.is_planner_tick(self.k)
        if planner_tick:
            self.pub_state_slow.publish(js)
        if self.setup.lockstep:
            self.pub_clock.publish(Clock(clock=ns_to_time(ns)))
            self._batch.add(ns, js)
            if planner_tick or self.k >= self.setup.n_ticks:
                self.pub_batch.publish(self._batch.message())
                self._batch.clear()

    def _parse_command(self, msg) -> np.ndarray | None:
        try:
            if msg.mode != self.mode:
                raise ValueError(f"mode '{msg.mode}' but the plant takes '{self.mode}'")
            idx = reorder(msg.name, self.names, "valve_commands")
            return finite_array(msg.command, len(self.names), "valve_commands.command")[idx]
        except ValueError as exc:
            self._errors += 1
            self.get_logger().error(f"rejected valve command: {exc}", throttle_duration_sec=1.0)
            return None

    def _on_estop(self, msg) -> None:
        if bool(msg.data) != self.estop:
            self.estop = bool(msg.data)
            if self.estop:
                self.get_logger().warn(f"e-stop engaged at tick {self.k}: valves neutral")
            else:
                self.get_logger().info(f"e-stop released at tick {self.k}")

    def _advance(self, command: np.ndarray) -> None:
        if self.estop:   # belt and braces: neutral from the next control period on, whatever arrives
            command = self.neutral
        self.plant.step(command, self.dt)
        self.k += 1
        self._publish_state()
        if self.k % self._progress_every == 0:
            print(f"{PROGRESS_PREFIX}{self.k * self.dt:.3f}", flush=True)
        if self.k >= self.setup.n_ticks:
            self.get_logger().info(f"run complete at t = {self.k * self.dt:.3f} s")
            self.finished = True
            # linger so that the last messages reach the recorder before the publishers go away
            self._linger = self.create_timer(self.setup.options.settle_time, self._end)

    def _end(self) -> None:
        """After the last tick: wait (bounded) until every subscriber, the recorder in particular, has
        acknowledged what this node published, then let the process end."""
        from rclpy.duration import Duration

        for pub in filter(None, (self.pub_clock, self.pub_state, self.pub_hyd, self.pub_state_slow, self.pub_batch)):
            getattr(pub, "_pub", pub).wait_for_all_acked(Duration(seconds=END_ACK_TIMEOUT))
        self.done = True

    # -- lockstep ---------------------------------------------------------------------------------------
    def _graph_ready(self) -> bool:
        for w in self.setup.options.wait_for:
            topic, _, count = w.rpartition(":")
            if self.count_subscribers(topic) < int(count):
                return False
        return True

    def _lockstep_watch(self) -> None:
        now = time.monotonic()
        if self.done or self.finished:
            return
        if not self.started:
            if self._graph_ready():
                if self._t_ready is None:
                    self._t_ready = now
                elif now - self._t_ready >= self.setup.options.settle_time:
                    self.started = True
                    self.get_logger().info("graph ready: lockstep starts")
                    self._publish_state()
            elif now - self._t_wait > self.setup.options.startup_timeout:
                self.get_logger().fatal(f"graph not ready after {self.setup.options.startup_timeout} s "
                                        f"(wait_for {list(self.setup.options.wait_for)})")
                self.exit_code = 3
                self.done = True
            return
        if now - self._t_wait > self.setup.options.lockstep_timeout or self._controller_dead:
            if not self._controller_dead:
                self.get_logger().error(f"no valve command for tick {self.k} within "
                                        f"{self.setup.options.lockstep_timeout} s: valves neutral; controller "
                                        "presumed dead, the run goes on without waiting for it")
            self._controller_dead = True
            # advance a batch of ticks per watchdog call so a run without controller still finishes
            for _ in range(DEAD_BATCH):
                if self.finished:
                    break
                self._advance(self.neutral)

    def _on_command(self, msg) -> None:
        cmd = self._parse_command(msg)
        if not self.setup.lockstep:
            if cmd is not None:
                self._last_cmd = (cmd, time.monotonic())
            return
        if not self.started or self.finished:
            return
        k = time_to_ns(msg.header.stamp) // self.setup.period_ns
        if k != self.k:
            if k > self.k:
                self.get_logger().error(f"valve command for future tick {k} (now {self.k}) ignored")
            return
        self._controller_dead = False
        self._advance(self.neutral if cmd is None else cmd)

    # -- realtime ---------------------------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        """Integrate in real time: catch the plant up with the wall clock in whole control periods (a late
        timer gives several steps, at most ``MAX_CATCH_UP``; beyond that the lost time is skipped and logged)."""
        if self.finished:
            return
        now = time.monotonic()
        if not self.started:
            if not self._graph_ready():   # node.wait_for (scripts/run.py: the graph's readers are up)
                return
            self.started = True
            self._t0_wall = now
            self._publish_state()
            return
        cmd = self.neutral
        if self._last_cmd is not None and now - self._last_cmd[1] <= self.setup.options.input_timeout:
            cmd = self._last_cmd[0]
        due = int((now - self._t0_wall) / self.dt)
        steps = due - self.k
        if steps > MAX_CATCH_UP:
            self.get_logger().warn(f"real time lost: {steps * self.dt * 1e3:.0f} ms behind, skipping",
                                   throttle_duration_sec=2.0)
            self._t0_wall += (steps - MAX_CATCH_UP) * self.dt
            steps = MAX_CATCH_UP
        if self.estop:
            cmd = self.neutral
        for _ in range(max(steps, 0) - 1):
            self.plant.step(cmd, self.dt)
            self.k += 1
        if steps >= 1:
            self._advance(cmd)


def main(argv=None) -> int:
    return run_node(ActuationNode, argv)


if __name__ == "__main__":
    sys.exit(main())
