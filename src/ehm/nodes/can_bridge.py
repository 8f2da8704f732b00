"""CAN hardware bridge node: takes the actuation node's place on a machine (scenario ``actuation.kind: can``).

Topic contract (the actuation node's, README "Running on a machine"):

- in: /ehm/valve_commands (ehm_msgs/ValveCommand, the machine's ``can.command_mode``), /ehm/estop
  (std_msgs/Bool);
- out: /ehm/cylinder_states (sensor_msgs/JointState: x [m], ẋ [m/s], effort P_head·A_head − P_rod·A_rod
  [N]), /ehm/hydraulics (ehm_msgs/HydraulicState: measured pressures, the displacement flows A·ẋ, the pump
  flow as their meter-in sum, tipping moment 0: not measured), /ehm/cylinder_states/planner_rate (every
  planner_every-th state), all stamped with the ROS clock (real time) in the scenario's cylinder order;
  /diagnostics (diagnostic_msgs/DiagnosticArray: safety state, bus state, per-frame statistics and
  freshness, faults with their reason), every ``DIAGNOSTICS_PERIOD`` and at once when the safety state or
  the valves being live change;
- service ~/reset (std_srvs/Trigger): acknowledge a latched fault (refused while it persists).

All logic is in :class:`ehm.hardware.bridge.CanBridge` (DBC codec, deadband/current/ramp mapping, safety
state machine, command timeout -> neutral, heartbeat, bus reconnection); this node only translates. Its loop
(:meth:`CanBridgeNode.poll`, run_node's polling mode, no executor) sleeps to absolute deadlines at the
control rate, takes the valve commands and e-stops that arrived, runs one bridge update and publishes one
state per period — only while the sensor data is complete, plausible and fresh (every sensor frame at most
``can.timeouts.sensor`` old); otherwise it publishes no state (the valves are neutral then, and
/diagnostics says why), never a stale one as new. (An rclpy timer at 1 kHz slipped: 10-20 % of the
periods had no update on this machine, against < 1 % with absolute deadlines.)

The run starts at the first usable sensor data once ``node.wait_for`` holds (the graph's readers are up;
the command node's run clock starts at the first state, as with the actuation node; no state is published
before), a fault latched while waiting is acknowledged then (logged), and the run ends ``duration`` seconds
later: neutral frames, the bus closed, a timing
line (``TIMING_PREFIX`` + JSON: the share of 1 kHz periods with fresh sensor data,
:mod:`ehm.hardware.freshness`) in the log.
"""

from __future__ import annotations

import gc
import json
import math
import os
import sys
import time

from rclpy.node import Node

from ehm.config import ConfigError
from ehm.hardware.codec import acquisition_time
from ehm.hardware.diagnostics import Diagnostic, Level
from ehm.hardware.freshness import FreshnessMeter
from ehm.hardware.launch import BRIDGE_NODE_NAME, bridge_for_scenario
from ehm.hardware.safety import BridgeState
from ehm.nodes.topics import node_topic
from ehm.nodes.safety import fq_name
from ehm.nodes.common import (TOPICS, control_publisher, control_subscription, node_config, node_kwargs, qos,
                              run_node)
from ehm.nodes.convert import StateMessages
from ehm.nodes.graph import node_setup
from ehm.nodes.qos import latched_qos
from ehm.runner import PROGRESS_PREFIX
from ehm.signals import CylinderMeasurement

#: Run time [s] between two progress lines (read by the runner, as the actuation node's).
PROGRESS_PERIOD = 0.1
#: Period of the /diagnostics array [s] (besides one at every change of the safety state or of the valves
#: being live). Assembling it takes about a control period in Python: at 1 Hz that costs < 0.1 % of the
#: periods their freshness, at 10 Hz it cost about 1 %.
DIAGNOSTICS_PERIOD = 1.0
#: Longest wait [s] at the end of a run for the subscribers to acknowledge the last messages.
END_ACK_TIMEOUT = 2.0
#: Prefix of the log line with the run's timing statistics (JSON).
TIMING_PREFIX = "EHM_CAN_TIMING "
DIAGNOSTICS_TOPIC = "/diagnostics"
#: Periods between two looks for a ~/reset request (an executor's wait set costs a fraction of a period
#: in Python; a reset is answered within 20 ms)
SERVICE_EVERY = 20


def diagnostic_array(ns: int, diagnostics):
    """DiagnosticArray of plain :class:`ehm.hardware.diagnostics.Diagnostic` records (1:1)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from ehm.nodes.common import header

    arr = DiagnosticArray(header=header(ns, ""))
    for d in diagnostics:
        arr.status.append(DiagnosticStatus(level=bytes([int(d.level)]), name=d.name, message=d.message,
                                           hardware_id=d.hardware_id,
                                           values=[KeyValue(key=k, value=v) for k, v in d.values.items()]))
    return arr


def apply_fifo(priority: int, log) -> bool:
    """Switch this thread to SCHED_FIFO ``priority`` (0: leave it); a warning where not permitted."""
    if priority <= 0:
        return False
    if os.sched_getscheduler(0) == os.SCHED_FIFO:
        return True
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        log.warn(f"SCHED_FIFO priority {priority} not permitted ({exc}): the bridge runs on the normal "
                 "scheduler (on a loaded machine its 1 kHz periods then slip)")
        return False
    log.info(f"bridge process under SCHED_FIFO priority {priority}")
    return True


class CanBridgeNode(Node):
    """See the module docstring. ``realtime_scheduler``: switch the process to the scenario's
    ``actuation.bridge_fifo`` (the node's own process, ``main``; not when a test builds it in-process)."""

    def __init__(self, realtime_scheduler: bool = False, **kwargs):
        super().__init__(BRIDGE_NODE_NAME, **node_kwargs(**kwargs))
        self.setup = node_setup(node_config(self))
        sc = self.setup.scenario
        if self.setup.lockstep:
            raise ConfigError("mode", "the CAN bridge runs on the wall clock: the scenario needs mode: realtime")
        self.executor_kind = self.setup.options.executor
        self.core = bridge_for_scenario(sc)
        self.fifo = apply_fifo(sc.actuation.bridge_fifo, self.get_logger()) if realtime_scheduler else False
        self.names = tuple(sc.names)
        if sorted(self.names) != sorted(self.core.names):
            raise ConfigError("can.sections", f"CAN sections {self.core.names} are not the cylinders {self.names}")
        self._order = [self.core.names.index(n) for n in self.names]
        self._identity_order = self._order == list(range(len(self.names)))
        cfg = self.core.config
        self.head_area = self.core.decoder.head_area[self._order]
        self.rod_area = self.core.decoder.rod_area[self._order]
        self._messages = StateMessages(self.names, self.head_area, self.rod_area)
        self.dt = self.setup.period_ns / 1e9
        # the freshness of each position frame (the controller's feedback), at the control rate
        self._pos_frames = tuple(dict.fromkeys(cfg.cylinder(n).position.message for n in self.names))
        self._meters = {f: FreshnessMeter(self.dt, self.core.codec.frames[f].cycle_time) for f in self._pos_frames}
        self.core.record_samples = False    # one measurement per period is all the node reads
        from diagnostic_msgs.msg import DiagnosticArray
        from ehm_msgs.msg import HydraulicState, ValveCommand
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        opts = self.setup.options
        self.pub_state = control_publisher(self, JointState, node_topic(self, TOPICS["cylinder_states"]), opts)
        self.pub_state_slow = self.create_publisher(JointState, node_topic(self, TOPICS["planner_rate_states"]),
                                                    qos(best_effort=opts.best_effort))
        self.pub_hyd = control_publisher(self, HydraulicState, node_topic(self, TOPICS["hydraulics"]), opts)
        self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos(100))
        # taken once per period by poll() (not woken per message): the inputs of the period, in order
        self._inputs = [(control_subscription(self, ValveCommand, node_topic(self, TOPICS["valve_commands"]), self._on_command, opts),
                         self._on_command),
                        (self.create_subscription(Bool, node_topic(self, TOPICS["estop"]), self._on_estop, latched_qos()), self._on_estop)]
        from ehm.nodes.safety import AuthorityWatch

        self.authority = AuthorityWatch(self, {node_topic(self, TOPICS["valve_commands"]): (fq_name(self, "controller"),
                                                                         *opts.authorised_publishers)})
        from ehm.nodes.active_watch import ActiveWatch

        #: the run starts once the managed nodes named in node.wait_for_active report active (the controller)
        self.active_watch = ActiveWatch(self, opts.wait_for_active)
        self._last_stamp_ns = -1   # stamp of the last published state [ns]
        try:
            from std_srvs.srv import Trigger

            self.create_service(Trigger, "~/reset", self._on_reset)
        except ImportError:   # std_srvs is part of common_interfaces; without it there is no remote reset
            self.get_logger().warn("std_srvs not available: no ~/reset service")
        self.done = False
        self.finished = False
        self.exit_code = 0
        self.t0: float | None = None           # monotonic time of the run's start (first usable data)
        self._created = time.monotonic()
        self.n_published = 0
        self.n_unusable = 0
        self.commands_rejected = 0
        self._state = None
        self._live = False
        self._next_diag = -math.inf
        self._next_progress = 0.0
        self._closed = False
        self.timing: dict = {}
        # a full collection of the process's start-up objects takes tens of ms, longer than the ECU's
        # heartbeat timeout: collect them once before the first update and keep them out of later ones
        gc.collect()
        gc.freeze()
        #: run_node's polling mode: poll() paces itself on absolute period deadlines (it sleeps until the
        #: next one), so run_node's own sleep between two polls is only a yield
        self.poll_period = 1e-6
        self._loop_t0: float | None = None
        self._k = 0
        self._end_at = math.inf
        self._service_executor = None
        self._deadline = -math.inf
        self.get_logger().info(
            f"CAN bridge: {cfg.bus.interface}:{cfg.bus.channel}, DBC {cfg.dbc}, sections {self.core.names}, "
            f"command mode {cfg.command_mode}, command timeout {cfg.timeouts.command * 1e3:.0f} ms, "
            f"worst-case bus load {self.core.codec.bus_load():.0%}")

    # -- inputs -----------------------------------------------------------------------------------------
    def _on_command(self, msg) -> None:
        if self.authority.rogues:   # not from the wired controller alone: none trusted (command timeout → neutral)
            return
        try:
            self.core.set_command(list(msg.name), list(msg.command), msg.mode, time.monotonic())
        except ValueError as exc:
            self.commands_rejected += 1
            self.get_logger().error(f"rejected valve command: {exc}", throttle_duration_sec=1.0)

    def _on_estop(self, msg) -> None:
        if bool(msg.data) != self.core.safety.estop:
            self.core.set_estop(bool(msg.data))
            log = self.get_logger()
            log.warn("e-stop engaged: valves neutral") if msg.data else log.info("e-stop released")

    def _on_reset(self, request, response):
        response.success, response.message = self.core.reset(time.monotonic())
        self.get_logger().info(f"fault reset requested: {response.message}")
        return response

    # -- the loop ----------------------------------------------------------------------------------------
    def poll(self) -> None:
        """One control period: sleep until its deadline, take the inputs that arrived, run the bridge update
        and publish; periods that passed while this process was stalled are skipped (the bridge core
        integrates real elapsed time itself). After the run: the linger, then ``done``."""
        if self._loop_t0 is None:
            self._loop_t0 = time.monotonic()
        deadline = self._loop_t0 + self._k * self.dt
        self._deadline = deadline
        now = time.monotonic()
        if now < deadline:
            time.sleep(deadline - now)
        if self.finished:
            if time.monotonic() >= self._end_at and not self.done:
                self._end()
        else:
            self._take_inputs()
            self._tick()
            if self._k % SERVICE_EVERY == 0:
                self._serve()
                self._check_authority()
        self._k = max(self._k + 1, int((time.monotonic() - self._loop_t0) / self.dt))

    def _take_inputs(self) -> None:
        for sub, cb in self._inputs:
            handle = sub.handle
            with handle:
                while True:
                    taken = handle.take_message(sub.msg_type, False)
                    if taken is None:
                        break
                    cb(taken[0])

    def _check_authority(self) -> None:
        """Every SERVICE_EVERY periods: a publisher other than the controller on /ehm/valve_commands → its
        commands (and the controller's: they cannot be told apart) are not taken, so the command timeout
        puts the valves neutral; logged and reported on /diagnostics until it is gone."""
        if self.authority.check():
            detail = self.authority.detail()
            log = self.get_logger()
            log.error(f"{detail}: valve commands ignored, valves neutral") if detail else \
                log.warn("publishers without authority gone: valve commands taken again")
            self._next_diag = -math.inf

    def _serve(self) -> None:
        """Answer a pending ~/reset request: an executor of its own for this node (the inputs were taken just
        before, so it finds the request, at most a message that arrived since, and runs their callbacks)."""
        if self._service_executor is None:
            from rclpy.executors import SingleThreadedExecutor

            self._service_executor = SingleThreadedExecutor(context=self.context)
            self._service_executor.add_node(self)
        self._service_executor.spin_once(timeout_sec=0.0)

    # -- the control period -----------------------------------------------------------------------------
    def _measurement(self) -> CylinderMeasurement:
        """The bridge's measurement in the scenario's cylinder order."""
        m = self.core.measurement()
        if self._identity_order:
            return m
        o = self._order
        return CylinderMeasurement(position=m.position[o], velocity=m.velocity[o], head_pressure=m.head_pressure[o],
                                   rod_pressure=m.rod_pressure[o], head_flow=m.head_flow[o], rod_flow=m.rod_flow[o],
                                   supply_pressure=m.supply_pressure, tank_pressure=m.tank_pressure,
                                   pump_flow=m.pump_flow, load_sensing_pressure=m.load_sensing_pressure)

    def _tick(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        status = self.core.update(now)
        for f, meter in self._meters.items():
            meter.update(now, f in status.frames)
        if status.state != self._state:
            self._on_transition(status.state)
        if status.valves_live != self._live:
            self._live = status.valves_live
            self._next_diag = -math.inf
        usable = self.core.measurement_usable(now)
        if self.t0 is None:
            if usable and self._graph_ready():
                self._start(now)
            elif now - self._created > self.setup.options.startup_timeout:
                why = "; ".join(str(d) for d in self.core.diagnostics() if d.level >= Level.WARN) if not usable \
                    else (f"the graph is not up (node.wait_for {list(self.setup.options.wait_for)}; not active "
                          f"yet: {self.active_watch.waiting_for()})")
                self.get_logger().fatal(f"the run did not start within {self.setup.options.startup_timeout} s: {why}")
                self.exit_code = 3
                self._finish(now)
                return
        if self.t0 is not None:
            if usable:
                self._publish_state()
            else:
                self.n_unusable += 1
        if now >= self._next_diag:
            self._publish_diagnostics(now)
        if self.t0 is not None:
            t = now - self.t0
            if t >= self._next_progress:
                print(f"{PROGRESS_PREFIX}{t:.3f}", flush=True)
                self._next_progress += PROGRESS_PERIOD
            if t >= self.setup.scenario.duration:
                self._finish(now)

    def _graph_ready(self) -> bool:
        """``node.wait_for`` ("topic:count": at least count subscribers; scripts/run.py lists the graph's
        readers) holds and the managed nodes of ``node.wait_for_active`` report active."""
        for w in self.setup.options.wait_for:
            topic, _, count = w.rpartition(":")
            if self.count_subscribers(topic) < int(count):
                return False
        return self.active_watch.all_active(time.monotonic())

    def _start(self, now: float) -> None:
        self.t0 = now
        for meter in self._meters.values():   # the meter's periods are the loop's: [deadline, deadline + dt)
            meter.begin(min(now, self._deadline))
        if self.core.state == BridgeState.FAULT:   # latched while the graph came up, before any run
            ok, msg = self.core.reset(now)
            self.get_logger().warn(f"fault latched before the run started ({self.core.safety.fault_reason}): "
                                   f"acknowledged at the start: {msg}")
        self.get_logger().info(f"graph ready: usable sensor data on the bus, the run starts "
                               f"({self.setup.scenario.duration:.3g} s, state {self.core.state.name})")

    def _publish_state(self) -> None:
        ns = self._sample_stamp_ns()
        if ns <= self._last_stamp_ns:
            return   # no sensor frame newer than the published state's: the controller has acted on it
        self._last_stamp_ns = ns
        js, hs = self._messages.fill(ns, self._measurement())
        self.pub_state.publish(js)
        self.pub_hyd.publish(hs)
        if self.n_published % self.setup.schedule.planner_every == 0:
            self.pub_state_slow.publish(js)
        self.n_published += 1

    def _sample_stamp_ns(self) -> int:
        """The measurement's time [ns]: the bus receive time of the oldest of its newest sensor frames (a
        state's stamp is when its data was acquired, ROS's convention), at most now. Not the publication's
        time: the controller evaluates its reference at the stamp, and the age of the sensor data at this
        update wanders between 0 and 1 ms as the ECU's and the bridge's 1 kHz loops drift against each
        other; stamped at the publication, that jitter entered the control error (offline, case 1 with
        the sample age jittering between 1 and 2 periods: RMS(x - x_p) 0.30 mm against 0.036 mm with a
        steady 2-period delay; over CAN: 0.8 mm and the spool chattering). An interface's timestamps that
        are not on the wall clock, or older than the sensor timeout: the update's time
        (:func:`ehm.hardware.codec.acquisition_time`)."""
        now_ns = self.get_clock().now().nanoseconds
        t = acquisition_time(self.core.decoder.values.values(), now_ns / 1e9, self.core.config.timeouts.sensor)
        return min(now_ns, int(round(t * 1e9)))

    def _on_transition(self, state: BridgeState) -> None:
        old, self._state = self._state, state
        tr = self.core.safety.transitions[-1] if self.core.safety.transitions else None
        why = tr.reason if tr is not None else ""
        log = self.get_logger()
        if state in (BridgeState.FAULT, BridgeState.BUS_OFF):
            log.error(f"bridge {state.name}: valves neutral: {why}")
        elif state == BridgeState.ESTOP:
            log.warn(f"bridge ESTOP: valves neutral ({why})")
        else:
            log.info(f"bridge {old.name if old is not None else '-'} -> {state.name} ({why})")
        self._next_diag = -math.inf   # publish the diagnostics of the new state in this period

    # -- diagnostics ------------------------------------------------------------------------------------
    def diagnostics(self, now: float) -> list[Diagnostic]:
        """The bridge core's diagnostics plus the node's: feedback freshness and state publication."""
        out = self.core.diagnostics()
        cfg = self.core.config
        hw = f"{cfg.bus.interface}:{cfg.bus.channel}"
        for f, meter in self._meters.items():
            n, fresh, skipped = meter.shares()
            age = meter.age(now)
            vals = {"age_ms": f"{age * 1e3:.2f}" if math.isfinite(age) else "never",
                    "fresh_periods": f"{fresh:.4f}" if n else "n/a",
                    "skipped_periods": f"{skipped:.4f}" if n else "n/a",
                    "periods": str(n), "cycle_ms": f"{meter.cycle * 1e3:.3g}"}
            level = Level.OK if age <= cfg.timeouts.sensor else Level.WARN
            out.append(Diagnostic(level, f"can_bridge/freshness/{f}",
                                  "sensor data fresh" if level == Level.OK else "sensor data not fresh", hw, vals))
        if self.authority.rogues:
            out.append(Diagnostic(Level.ERROR, "can_bridge/authority", self.authority.detail() +
                                  ": valve commands ignored, valves neutral", hw,
                                  {"rogues": ",".join(n for r in self.authority.rogues.values() for n in r)}))
        usable = self.core.measurement_usable(now)
        vals = {"published": str(self.n_published), "unusable_periods": str(self.n_unusable)}
        if usable:
            out.append(Diagnostic(Level.OK, "can_bridge/states", "publishing /ehm/cylinder_states", hw, vals))
        else:
            bad = [str(k) for k, v in self.core.decoder.values.items() if not v.plausible]
            vals["implausible"] = ", ".join(bad) or "none"
            age = self.core.sensor_age(now)
            vals["sensor_age_ms"] = f"{age * 1e3:.1f}" if math.isfinite(age) else "never"
            out.append(Diagnostic(Level.ERROR if self.t0 is not None else Level.WARN, "can_bridge/states",
                                  "no usable sensor data: /ehm/cylinder_states and /ehm/hydraulics not published",
                                  hw, vals))
        return out

    def _publish_diagnostics(self, now: float) -> None:
        self._next_diag = now + DIAGNOSTICS_PERIOD
        self.pub_diag.publish(diagnostic_array(self.get_clock().now().nanoseconds, self.diagnostics(now)))

    # -- end of the run ---------------------------------------------------------------------------------
    def _finish(self, now: float) -> None:
        self.finished = True
        self._publish_diagnostics(now)
        self.close()
        t_end = now if self.t0 is None else self.t0 + self.setup.scenario.duration
        self.timing = {f: m.summary(t_end) for f, m in self._meters.items()}
        self.timing["published"] = self.n_published
        self.timing["unusable_periods"] = self.n_unusable
        self.timing["commands_rejected"] = self.commands_rejected
        self.timing["transitions"] = [(round(tr.time - (self.t0 or tr.time), 4), tr.new.name, tr.reason)
                                      for tr in self.core.safety.transitions]
        print(f"{TIMING_PREFIX}{json.dumps(self.timing)}", flush=True)
        self.get_logger().info(f"run complete: {self.n_published} states published; bus closed after neutral frames")
        self._end_at = time.monotonic() + self.setup.options.settle_time   # linger for the recorder

    def _end(self) -> None:
        from rclpy.duration import Duration

        for pub in (self.pub_state, self.pub_hyd, self.pub_state_slow):
            getattr(pub, "_pub", pub).wait_for_all_acked(Duration(seconds=END_ACK_TIMEOUT))
        self.done = True

    def close(self) -> None:
        """Neutral frames and the bus closed (once; also when the process is stopped mid-run)."""
        if not self._closed:
            self._closed = True
            self.core.close()
        if self._service_executor is not None:
            self._service_executor.remove_node(self)
            self._service_executor.shutdown(timeout_sec=1.0)
            self._service_executor = None


def fifo_of_params_file(argv) -> int:
    """``scenario.actuation.bridge_fifo`` of the ``--params-file`` in ``argv`` (0 if there is none)."""
    import yaml

    from ehm.rosparams import unflatten

    args = list(argv)
    for i, a in enumerate(args[:-1]):
        if a == "--params-file":
            try:
                with open(args[i + 1]) as fh:
                    doc = yaml.safe_load(fh) or {}
                params = unflatten(next(iter(doc.values()))["ros__parameters"])
                return int(params.get("scenario", {}).get("actuation", {}).get("bridge_fifo", 0))
            except (OSError, ValueError, KeyError, TypeError, AttributeError, StopIteration, yaml.YAMLError):
                return 0   # the node reports a bad params file itself, naming the key
    return 0


def main(argv=None) -> int:
    # the scheduler before rclpy starts its middleware threads, so that they inherit it: the DDS threads
    # deliver the valve commands and must not wait behind the machine's normal-priority load
    prio = fifo_of_params_file(sys.argv if argv is None else argv)
    if prio > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except OSError:
            pass   # the node warns (apply_fifo)
    return run_node(lambda: CanBridgeNode(realtime_scheduler=True), argv)


if __name__ == "__main__":
    sys.exit(main())
