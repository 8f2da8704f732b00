"""The layer nodes in real-time mode (scenario ``mode: realtime``): their wall-clock paths, one mixin per
layer node, beside the lockstep path (``act()``, driven by :class:`ehm.nodes.lockstep.Ticker`) in the node
itself. Each mixin only reads the node's inputs and calls the node's layer; the layers' behaviour (e-stop,
stale plan, dead input) is the same in both modes (:mod:`ehm.sim.layers`).

- **command** (:class:`CommandWallClock`): every state from /ehm/cylinder_states initialises the layer and
  feeds the goal monitor; a timer at the command rate publishes the setpoint of the run clock's time.
- **planner** (:class:`PlannerWallClock`): a timer at the planner rate takes the newest setpoint, state and
  hydraulic state and publishes the sample stamped with the wall clock.
- **controller** (:class:`ControllerWallClock`): newest-sample inputs; each command is computed on the
  arrival of a state, at the time of its stamp, and stamped with it (the actuation node and the analysis
  measure its age from there); a plan is taken from the first state at or after its stamp, so the reference
  is never propagated backwards (:class:`ehm.realtime.plan_gate.PlanGate`).
- **actuation** (:class:`ActuationWallClock`): once the graph is up (``node.wait_for``: the readers of the
  states, plan and setpoints) the plant is stepped over every control period that is due, woken by the
  node's own spin loop in its process (precise wake-ups) or else by a wall timer; a late wake-up never
  skips a period, it steps all that are due (at most ``MAX_CATCH_UP``; beyond, the clock is shifted and the
  loss logged), each period with the freshest valid command and its own published state stamped with the
  period's time t_k (:mod:`ehm.realtime.periods`); a command whose stamp (that of the state it was computed
  from) is older than ``node.input_timeout`` [s] → neutral. With ``node.period_record`` set the record of
  every period is written there at the end (npz).
"""

from __future__ import annotations

import time

from ehm.nodes.adapter import stamp_ns_of
from ehm.nodes.convert import planned_msg
from ehm.realtime.periods import NO_COMMAND, PeriodClock, PeriodLog

#: Most control periods the actuation node steps at once to catch up with the clock, each with its own
#: published state; beyond, the periods are not simulated (the clock is shifted, logged).
MAX_CATCH_UP = 5
#: Longest the actuation node's real-time spin loop waits in the executor before it looks at the clock [s].
MAX_WAIT = 0.02


class CommandWallClock:
    """Real-time path of :class:`ehm.nodes.command.CommandNode`."""

    def _now(self) -> float:
        """Run time [s]: sim time in lockstep (of the last command tick), wall time since start otherwise."""
        if self.lockstep:
            return self._sim_t
        self._t0_wall = self._t0_wall or time.monotonic()
        return time.monotonic() - self._t0_wall

    def _on_state(self, meas, msg) -> None:   # real time: every state
        self._measured(stamp_ns_of(msg), meas)
        if self.goals is not None:   # real time: every state is monitored
            self.goals.observe(self._now(), meas)

    def _realtime_tick(self):
        if self.initialised:
            t = self._now()
            self._estop_transition(t, self._last_meas)
            self._publish(self.get_clock().now().nanoseconds, self.layer.tick(t))
            if self.goals is not None:
                self.goals.settle()


class PlannerWallClock:
    """Real-time path of :class:`ehm.nodes.planner.PlannerNode`."""

    def _realtime_tick(self):
        if not self.initialised:
            return
        ns = self.get_clock().now().nanoseconds
        t = ns / 1e9
        sp = self.latest.pop("setpoint", None)
        if sp is not None:
            self._set_setpoint(t, sp)
        self._observe(self.latest.get("state"), self.latest.get("hyd"))
        self.pub.publish(planned_msg(ns, self.names, self._plan(t, self.latest.get("state"))))


class ControllerWallClock:
    """Real-time path of :class:`ehm.nodes.controller.ControllerNode` (``_plans``: its PlanGate,
    ``_acted_ns``: the stamp of the last state acted on)."""

    def _realtime_plan(self, sample, msg) -> None:
        self._plans.put(stamp_ns_of(msg) / 1e9, sample)

    def _realtime_hyd(self, hs, msg) -> None:
        js = self.latest.get("state")
        if js is not None:
            self._realtime_tick(js, js)

    def _realtime_tick(self, js, msg) -> None:
        """Act on the newest state once the hydraulic state of its period is there too (the law reads
        both; a lost one skips that period: the actuation node holds the previous command over it)."""
        ns = stamp_ns_of(msg)   # the state's own time: the command answers it and carries its stamp
        hs = self.latest.get("hyd")
        if ns == self._acted_ns or (self.reads_hydraulics and (hs is None or stamp_ns_of(hs) < ns)):
            return
        self._acted_ns = ns
        t = ns / 1e9
        if (plan := self._plans.take(t)) is not None:
            self.layer.set_plan(*plan)
        self._control(ns, t, js, hs)


class ActuationWallClock:
    """Real-time path of :class:`ehm.nodes.actuation.ActuationNode` (``_last_cmd``: the freshest valid
    command, its stamp and arrival [ns]; ``clock``/``periods``: the period clock and record)."""

    def _on_command(self, cmd, msg) -> None:
        self._last_cmd = (cmd, stamp_ns_of(msg), time.time_ns())

    def _start_realtime(self) -> None:
        self.clock = PeriodClock(time.time_ns(), self.setup.period_ns, MAX_CATCH_UP)
        if self.options.period_record:
            self.periods = PeriodLog(self.setup.n_ticks + 1)
        self._publish_state()

    def _on_period_timer(self) -> None:
        """Real time, driven by any executor (an in-process graph, a test's own spin): the timer only wakes
        the node; which periods are due and what each is stepped with is the period clock's, as in
        :meth:`spin_once` (a late timer steps every period due, each with its own state)."""
        if self.finished or self.done:
            return
        if self.clock is None:
            self.gate.poll()
        elif self.clock.until_next(time.time_ns()) <= 0:
            self._realtime_step()

    def spin_once(self, executor) -> None:
        """The process's spin loop (:func:`ehm.nodes.process.run_node`), which replaces the period timer
        (cancelled at the first call: its wake-ups would only cost CPU). Real time: serve the executor
        until the next period is due (at most MAX_WAIT), then step every period due and serve the executor
        once more without waiting (its other work is served even when behind). Lockstep: one spin_once."""
        timer = getattr(self, "_period_timer", None)
        if timer is not None:
            timer.cancel()
            self.destroy_timer(timer)
            self._period_timer = None
        if self.lockstep or self.finished or self.done:
            executor.spin_once(timeout_sec=0.05)
            return
        if self.clock is None:
            self.gate.poll()
            executor.spin_once(timeout_sec=MAX_WAIT)
            return
        wait = self.clock.until_next(time.time_ns())
        if wait > 0:
            executor.spin_once(timeout_sec=min(wait / 1e9, MAX_WAIT))
            return
        self._realtime_step()
        executor.spin_once(timeout_sec=0.0)

    def _realtime_step(self) -> None:
        """Step the plant over every period due, each with the freshest valid command and its own state."""
        now = time.time_ns()
        skipped = self.clock.skipped
        due = self.clock.due(now)
        if self.clock.skipped > skipped:
            self.rt_skipped = self.clock.skipped * self.dt
            self._log_lost(lambda: f"real time lost: {self.clock.skipped - skipped} periods beyond {MAX_CATCH_UP} "
                                   f"behind not simulated ({self.clock.skipped} so far)")
        timeout_ns = self.options.input_timeout * 1e9
        for _ in range(due):
            if self.finished:
                return
            cmd, stamp, arrival = self.neutral, NO_COMMAND, NO_COMMAND
            if self._last_cmd is not None and self.clock.stamp(self.k) - self._last_cmd[1] <= timeout_ns:
                cmd, stamp, arrival = self._last_cmd
            if self.periods is not None:
                self.periods.record(self.clock.stamp(self.k + 1), now, stamp, arrival)
            self.clock.k = self.k + 1
            self._advance(cmd)

    def close(self) -> None:
        """Write the period record (real time, ``node.period_record`` set)."""
        if self.periods is not None:
            self.periods.save(self.options.period_record, self.setup.period_ns, self.clock.skipped)
            self.periods = None
