"""CAN hardware bridge node: takes the actuation node's place on a machine (scenario ``actuation.kind: can``).

Topic contract (the actuation node's, README "Running on a machine"):

- in: /ehm/valve_commands (ehm_msgs/ValveCommand, the machine's ``can.command_mode``), /ehm/estop
  (std_msgs/Bool);
- out: /ehm/cylinder_states (sensor_msgs/JointState: x [m], ẋ [m/s], effort P_head·A_head − P_rod·A_rod
  [N]), /ehm/hydraulics (ehm_msgs/HydraulicState: measured pressures, the displacement flows A·ẋ, the pump
  flow as their meter-in sum, tipping moment 0: not measured), /ehm/cylinder_states/planner_rate (every
  planner_every-th state), all stamped with the ROS clock (real time) in the scenario's cylinder order;
  /diagnostics (diagnostic_msgs/DiagnosticArray: safety state, bus state, per-frame statistics and
  freshness, faults with their reason), every ``DIAGNOSTICS_PERIOD`` and at once on a state change;
- service ~/reset (std_srvs/Trigger): acknowledge a latched fault (refused while it persists).

All logic is in :class:`ehm.hardware.bridge.CanBridge` (DBC codec, deadband/current/ramp mapping, safety
state machine, command timeout -> neutral, heartbeat, bus reconnection); this node only translates. A timer
at the control rate runs one bridge update and publishes one state per period — only while the sensor data
is complete, plausible and fresh (every sensor frame at most ``can.timeouts.sensor`` old); otherwise it
publishes no state (the valves are neutral then, and /diagnostics says why), never a stale one as new.

The run starts at the first usable sensor data (the command node's run clock starts at the first state,
as with the actuation node) and ends ``duration`` seconds later: neutral frames, the bus closed, a timing
line (``TIMING_PREFIX`` + JSON: the share of 1 kHz periods with fresh sensor data,
:mod:`ehm.hardware.freshness`) in the log.
"""

from __future__ import annotations

import gc
import json
import math
import sys
import time

from rclpy.node import Node

from ehm.config import ConfigError
from ehm.hardware.diagnostics import Diagnostic, Level
from ehm.hardware.freshness import FreshnessMeter
from ehm.hardware.launch import BRIDGE_NODE_NAME, bridge_for_scenario
from ehm.hardware.safety import BridgeState
from ehm.nodes.common import (TOPICS, control_publisher, control_subscription, hydraulics_msg, node_config,
                              node_kwargs, qos, run_node, state_msg)
from ehm.nodes.graph import node_setup
from ehm.runner import PROGRESS_PREFIX
from ehm.signals import CylinderMeasurement

#: Run time [s] between two progress lines (read by the runner, as the actuation node's).
PROGRESS_PERIOD = 0.1
#: Period of the /diagnostics array [s] (besides one at every safety state change).
DIAGNOSTICS_PERIOD = 0.1
#: Longest wait [s] at the end of a run for the subscribers to acknowledge the last messages.
END_ACK_TIMEOUT = 2.0
#: Prefix of the log line with the run's timing statistics (JSON).
TIMING_PREFIX = "EHM_CAN_TIMING "
DIAGNOSTICS_TOPIC = "/diagnostics"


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


class CanBridgeNode(Node):
    def __init__(self, **kwargs):
        super().__init__(BRIDGE_NODE_NAME, **node_kwargs(**kwargs))
        self.setup = node_setup(node_config(self))
        sc = self.setup.scenario
        if self.setup.lockstep:
            raise ConfigError("mode", "the CAN bridge runs on the wall clock: the scenario needs mode: realtime")
        self.executor_kind = self.setup.options.executor
        self.core = bridge_for_scenario(sc)
        self.names = tuple(sc.names)
        if sorted(self.names) != sorted(self.core.names):
            raise ConfigError("can.sections", f"CAN sections {self.core.names} are not the cylinders {self.names}")
        self._order = [self.core.names.index(n) for n in self.names]
        cfg = self.core.config
        self.head_area = self.core.decoder.head_area[self._order]
        self.rod_area = self.core.decoder.rod_area[self._order]
        self.dt = self.setup.period_ns / 1e9
        # the freshness of each position frame (the controller's feedback), at the control rate
        self._pos_frames = tuple(dict.fromkeys(cfg.cylinder(n).position.message for n in self.names))
        self._meters = {f: FreshnessMeter(self.dt, self.core.codec.frames[f].cycle_time) for f in self._pos_frames}
        self._arrived: set[str] = set()
        self.core.on_sample.append(lambda s: self._arrived.add(s.frame))
        from diagnostic_msgs.msg import DiagnosticArray
        from ehm_msgs.msg import HydraulicState, ValveCommand
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        opts = self.setup.options
        self.pub_state = control_publisher(self, JointState, TOPICS["cylinder_states"], opts)
        self.pub_state_slow = self.create_publisher(JointState, TOPICS["planner_rate_states"],
                                                    qos(best_effort=opts.best_effort))
        self.pub_hyd = control_publisher(self, HydraulicState, TOPICS["hydraulics"], opts)
        self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos(100))
        control_subscription(self, ValveCommand, TOPICS["valve_commands"], self._on_command, opts)
        self.create_subscription(Bool, TOPICS["estop"], self._on_estop, qos(10))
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
        self._next_diag = -math.inf
        self._next_progress = 0.0
        self._closed = False
        self.timing: dict = {}
        self._timer = self.create_timer(self.dt, self._tick)
        self.get_logger().info(
            f"CAN bridge: {cfg.bus.interface}:{cfg.bus.channel}, DBC {cfg.dbc}, sections {self.core.names}, "
            f"command mode {cfg.command_mode}, command timeout {cfg.timeouts.command * 1e3:.0f} ms, "
            f"worst-case bus load {self.core.codec.bus_load():.0%}")

    # -- inputs -----------------------------------------------------------------------------------------
    def _on_command(self, msg) -> None:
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

    # -- the control period -----------------------------------------------------------------------------
    def _measurement(self) -> CylinderMeasurement:
        """The bridge's measurement in the scenario's cylinder order."""
        m = self.core.measurement()
        o = self._order
        return CylinderMeasurement(position=m.position[o], velocity=m.velocity[o], head_pressure=m.head_pressure[o],
                                   rod_pressure=m.rod_pressure[o], head_flow=m.head_flow[o], rod_flow=m.rod_flow[o],
                                   supply_pressure=m.supply_pressure, tank_pressure=m.tank_pressure,
                                   pump_flow=m.pump_flow, load_sensing_pressure=m.load_sensing_pressure)

    def _tick(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        self._arrived.clear()
        status = self.core.update(now)
        for f, meter in self._meters.items():
            meter.update(now, f in self._arrived)
        if status.state != self._state:
            self._on_transition(status.state)
        usable = self.core.measurement_usable(now)
        if self.t0 is None:
            if usable:
                self._start(now)
            elif now - self._created > self.setup.options.startup_timeout:
                self.get_logger().fatal(f"no usable sensor data within {self.setup.options.startup_timeout} s: "
                                        + "; ".join(str(d) for d in self.core.diagnostics() if d.level >= Level.WARN))
                self.exit_code = 3
                self._finish(now)
                return
        if usable:
            self._publish_state()
        elif self.t0 is not None:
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

    def _start(self, now: float) -> None:
        self.t0 = now
        for meter in self._meters.values():
            meter.begin(now)
        # a full collection of the process's start-up objects takes tens of ms, longer than the ECU's
        # heartbeat timeout: collect them once now and keep them out of later collections
        gc.collect()
        gc.freeze()
        self.get_logger().info(f"graph ready: usable sensor data on the bus, the run starts "
                               f"({self.setup.scenario.duration:.3g} s, state {self.core.state.name})")

    def _publish_state(self) -> None:
        ns = self.get_clock().now().nanoseconds
        meas = self._measurement()
        js = state_msg(ns, self.names, meas, self.head_area, self.rod_area)
        self.pub_state.publish(js)
        self.pub_hyd.publish(hydraulics_msg(ns, self.names, meas, 0.0))
        if self.n_published % self.setup.schedule.planner_every == 0:
            self.pub_state_slow.publish(js)
        self.n_published += 1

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
            s = meter.summary()
            age = meter.age(now)
            vals = {"age_ms": f"{age * 1e3:.2f}" if math.isfinite(age) else "never",
                    "fresh_periods": f"{s['fresh']:.4f}" if s["periods"] else "n/a",
                    "skipped_periods": f"{s['skipped']:.4f}" if s["periods"] else "n/a",
                    "periods": str(s["periods"]), "cycle_ms": f"{s['cycle_ms']:.3g}"}
            level = Level.OK if age <= cfg.timeouts.sensor else Level.WARN
            out.append(Diagnostic(level, f"can_bridge/freshness/{f}",
                                  "sensor data fresh" if level == Level.OK else "sensor data not fresh", hw, vals))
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
        self._linger = self.create_timer(self.setup.options.settle_time, self._end)

    def _end(self) -> None:
        from rclpy.duration import Duration

        self._linger.cancel()
        for pub in (self.pub_state, self.pub_hyd, self.pub_state_slow):
            getattr(pub, "_pub", pub).wait_for_all_acked(Duration(seconds=END_ACK_TIMEOUT))
        self.done = True

    def close(self) -> None:
        """Neutral frames and the bus closed (once; also when the process is stopped mid-run)."""
        if not self._closed:
            self._closed = True
            self.core.close()


def main(argv=None) -> int:
    return run_node(CanBridgeNode, argv)


if __name__ == "__main__":
    sys.exit(main())
