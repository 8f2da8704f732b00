"""Simulated valve/sensor ECU: the simulated plant behind the CAN bus, in its own process.

It plays the machine's side of the DBC: it decodes the bridge's spool frames and heartbeat (checksum and
counter checked; rejected frames are counted in ECU_Status.RxErrors and ignored), turns solenoid
currents into spool openings through the valve's current characteristic
(:func:`ehm.hardware.codec.opening_of_current`, the calibration of the ``can:`` mapping unless
``can.ecu.valve_truth`` patches it), steps the plant (built by :func:`ehm.sim.build.build_plant` from a
scenario mapping) at the scenario's control period, and sends the sensor and status frames at the DBC's
cycle times with counters and checksums.

Its own safety, as a valve ECU has it: a section is neutral unless the last valid bridge heartbeat is at
most ``timeouts.heartbeat`` old, reports state ENABLED and no e-stop, the ECU's own e-stop input is
released, and the section's last valid spool frame is at most ``timeouts.heartbeat`` old with Enable 1.

Plant commands: the rig's plant takes the spool opening directly; the arm's plant takes a flow, so the
opening u is given to it as the flow whose spool command (``LoadSensingCircuit.spool_commands``) is u:
Q = sign(u)·max(|u| − overlap, 0)/(1 − overlap)·Q_nominal (exact for |u| ≥ overlap; inside the overlap
the spool then rests at 0 instead of inside the overlap, which meters no flow either way).

Real time: :meth:`SimulatedEcu.run` sleeps to absolute period deadlines on ``time.monotonic``; when it
wakes late it integrates every elapsed period (zero-order hold of the newest command) up to
``MAX_CATCH_UP`` periods, beyond that it drops the backlog (counted as an overrun) so that the plant stays
on the wall clock. Lateness statistics are kept (:class:`TimingStats`).

Fault injection (tests): :class:`Fault` specs ``kind:target@start[-end]`` (seconds of ECU time):
``corrupt_checksum:<frame>``, ``drop:<frame|all>``, ``repeat_counter:<frame>``,
``stuck:<cylinder>.<quantity>`` (the sensor keeps its value), ``error_code:<cylinder>.<quantity>``
(the sensor sends its Error code), ``saturate:<cylinder>.<quantity>`` (the DBC maximum),
``stop:all`` (the ECU goes silent and stops reacting), ``estop:input`` (the machine e-stop input).
Quantities: position, velocity, head_pressure, rod_pressure; ``system.supply_pressure`` and
``system.load_sensing_pressure`` for the machine-wide sensors.

Command line (``python -m ehm.hardware.ecu --help``)::

    python -m ehm.hardware.ecu --scenario config/scenarios/case1_constrained.yaml \\
        --interface ehm_loopback --channel rig --duration 10 --fault stuck:cylinder.position@3
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from ehm.hardware.codec import (DIRECTION_A, DIRECTION_B, FrameCodec, FrameIntake, opening_of_current)
from ehm.hardware.config import CanConfig, SectionMap, load_scenario_can_config
from ehm.hardware.e2e import RollingCounter

#: Most control periods integrated in one wake-up before the backlog is dropped.
MAX_CATCH_UP = 20
FAULT_KINDS = ("corrupt_checksum", "drop", "repeat_counter", "stuck", "error_code", "saturate", "stop", "estop")


@dataclass(frozen=True)
class Fault:
    """An injected fault active for ECU time in [start, end) [s]."""

    kind: str
    target: str
    start: float = 0.0
    end: float = math.inf

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r} (one of {FAULT_KINDS})")
        if not self.end > self.start:
            raise ValueError(f"fault {self.kind}:{self.target} needs end > start")

    @classmethod
    def parse(cls, text: str) -> "Fault":
        """``kind:target@start[-end]`` (times [s]; ``@start`` optional = from the start)."""
        try:
            head, _, when = text.partition("@")
            kind, _, target = head.partition(":")
            start, end = 0.0, math.inf
            if when:
                a, _, b = when.partition("-")
                start = float(a)
                end = float(b) if b else math.inf
        except ValueError as exc:
            raise ValueError(f"bad fault spec {text!r} (kind:target@start[-end]): {exc}") from exc
        return cls(kind, target or "all", start, end)

    def active(self, t: float) -> bool:
        return self.start <= t < self.end


@dataclass
class TimingStats:
    """Wake-up lateness after each period deadline [s] and the plant integration time per wake-up [s]."""

    lateness: list
    compute: list
    overruns: int = 0
    steps: int = 0

    def summary(self) -> dict:
        lat = np.asarray(self.lateness) * 1e3
        comp = np.asarray(self.compute) * 1e3
        q = (lambda a, p: float(np.percentile(a, p)) if a.size else math.nan)
        return {"wakeups": int(lat.size), "steps": self.steps, "overruns": self.overruns,
                "lateness_ms": {"p50": q(lat, 50), "p99": q(lat, 99), "p99.9": q(lat, 99.9),
                                "max": float(lat.max()) if lat.size else math.nan},
                "late_over_1ms": float(np.mean(lat > 1.0)) if lat.size else math.nan,
                "compute_ms": {"p50": q(comp, 50), "p99": q(comp, 99), "max": float(comp.max()) if comp.size else math.nan}}


class SimulatedEcu:
    """See the module docstring.

    Parameters
    ----------
    config : CanConfig
    plant : ValveControlledCylinder or WorkingArmPlant
        Built with ``build_plant``; its ``names`` must be the mapping's sections.
    period : float
        Control period of the plant [s].
    bus : can.BusABC
    faults : sequence of Fault
    codec : FrameCodec, optional
    """

    def __init__(self, config: CanConfig, plant, period: float, bus, faults: Sequence[Fault] = (),
                 codec: Optional[FrameCodec] = None):
        self.config = config
        self.codec = codec or FrameCodec(config)
        self.plant = plant
        self.names = config.names
        if sorted(plant.names) != sorted(self.names):
            raise ValueError(f"plant cylinders {plant.names} are not the CAN sections {self.names}")
        self._plant_index = [self.names.index(n) for n in plant.names]
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s, got {period}")
        self.period = float(period)
        self.bus = bus
        self.faults = list(faults)
        for f in self.faults:
            self._check_fault_target(f)
        self.truth = [self._truth(s) for s in config.sections]
        self.intake = FrameIntake(self.codec, self.codec.valve_frames() + (config.heartbeat,), 0)
        self._valve = {s.message: None for s in config.sections}     # (values, received)
        self._heartbeat: Optional[tuple[dict, float]] = None
        self._ever_heartbeat = False
        self.rx_errors = 0
        self.openings = np.zeros(len(self.names))
        self._counters = {name: RollingCounter() for name in self.codec.sensor_frames() + (config.status,)}
        self._due: dict[str, float] = {}
        self._frozen: dict[tuple[str, str], float] = {}
        self._t0: Optional[float] = None
        self._k = 0
        self.state = "INIT"
        self.sent = {}
        self.timing = TimingStats([], [])
        self.log: list = []          # (ECU time, sent measurement) of every sensor transmission, if enabled
        self.keep_log = False
        self._flows = None
        if getattr(plant, "command_mode", "spool") == "flow":
            secs = {s.name: s for s in plant.params.sections}
            self._flows = [(secs[n].nominal_flow_head, secs[n].nominal_flow_rod, secs[n].overlap) for n in self.names]

    def _truth(self, s: SectionMap) -> SectionMap:
        patch = self.config.ecu.valve_truth.get(s.name)
        if not patch:
            return s
        import dataclasses

        return dataclasses.replace(s, **patch)

    def _check_fault_target(self, f: Fault) -> None:
        if f.kind in ("corrupt_checksum", "drop", "repeat_counter"):
            if f.target != "all" and f.target not in self.codec.frames:
                raise ValueError(f"fault {f.kind}: unknown frame {f.target!r}")
        elif f.kind in ("stuck", "error_code", "saturate"):
            self._sensor_map(f.target)

    def _sensor_map(self, target: str):
        who, _, q = target.partition(".")
        if who == "system":
            sm = getattr(self.config, q, None) if q in ("supply_pressure", "load_sensing_pressure") else None
        else:
            try:
                sm = self.config.cylinder(who).maps().get(q)
            except KeyError:
                sm = None
        if sm is None:
            raise ValueError(f"unknown sensor {target!r} (cylinder.quantity or system.supply_pressure)")
        return sm

    # ------------------------------------------------------------------ helpers
    def time_of(self, now: float) -> float:
        """ECU time [s] (since the first step)."""
        return 0.0 if self._t0 is None else now - self._t0

    def _fault(self, kind: str, target: str, t: float) -> bool:
        return any(f.kind == kind and (f.target == target or f.target == "all") and f.active(t) for f in self.faults)

    def _receive(self, now: float) -> None:
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            frame, verdict = self.intake.accept(msg, now)
            if frame is None:
                continue
            if verdict != "ok" and not verdict.startswith("lost"):
                self.rx_errors += 1
                continue
            if frame.name == self.config.heartbeat:
                self._heartbeat = (frame.values, now)
                self._ever_heartbeat = True
            else:
                self._valve[frame.name] = (frame.values, now)

    def heartbeat_ok(self, now: float) -> bool:
        return self._heartbeat is not None and now - self._heartbeat[1] <= self.config.timeouts.heartbeat

    def _update_openings(self, now: float, t: float) -> None:
        hb_ok = self.heartbeat_ok(now)
        estop_in = self._fault("estop", "input", t)
        hb = self._heartbeat[0] if self._heartbeat else {}
        bridge_enabled = hb_ok and hb.get("State") == "ENABLED" and not hb.get("EStop")
        if not self._ever_heartbeat:
            self.state = "INIT"
        elif not hb_ok:
            self.state = "HEARTBEAT_LOST"
        else:
            self.state = "ACTIVE" if bridge_enabled and not estop_in else "READY"
        live = bridge_enabled and not estop_in
        for i, (sec, truth) in enumerate(zip(self.config.sections, self.truth)):
            rec = self._valve.get(sec.message)
            u = 0.0
            if live and rec is not None and now - rec[1] <= self.config.timeouts.heartbeat:
                vals = rec[0]
                if vals.get("Enable") == 1 and vals.get("Direction") in (DIRECTION_A, DIRECTION_B):
                    u = opening_of_current(truth, vals["Direction"], float(vals["Current"]))
            self.openings[i] = u

    def plant_command(self) -> np.ndarray:
        """The plant's input for the current openings (plant cylinder order)."""
        u = self.openings
        if self._flows is not None:
            q = np.zeros(len(u))
            for i, (qh, qr, ov) in enumerate(self._flows):
                mag = max(abs(u[i]) - ov, 0.0) / (1.0 - ov)
                q[i] = math.copysign(mag * (qh if u[i] > 0 else qr), u[i]) if mag > 0 else 0.0
            return q[self._plant_index]
        return np.asarray(u, dtype=float)[self._plant_index]

    def _values(self, name: str, meas, t: float) -> dict:
        """Physical DBC values of sensor frame ``name`` from a plant measurement (with sensor faults)."""
        out = {}
        for key, sm in self._frame_maps(name):
            who, q = key
            if who == "system":
                si = float(getattr(meas, q))
            else:
                j = list(self.plant.names).index(who)
                si = float(getattr(meas, q)[j])
            target = f"{who}.{q}"
            lo, hi = self.codec.signal_limits(sm.message, sm.signal)
            if self._fault("error_code", target, t):
                out[sm.signal] = self.codec.choice_value(sm.message, sm.signal, "Error")
                continue
            if self._fault("saturate", target, t):
                out[sm.signal] = hi
                continue
            v = sm.from_si(si)
            v = lo if not math.isfinite(v) else min(max(v, lo), hi)   # a sensor saturates at its range
            if self._fault("stuck", target, t):
                v = self._frozen.setdefault((who, q), v)
            else:
                self._frozen.pop((who, q), None)
            out[sm.signal] = v
        return out

    def _frame_maps(self, name: str):
        cache = getattr(self, "_maps_cache", None)
        if cache is None:
            cache = {}
            for cyl in self.config.cylinders:
                for q, sm in cyl.maps().items():
                    cache.setdefault(sm.message, []).append(((cyl.name, q), sm))
            for q in ("supply_pressure", "load_sensing_pressure"):
                sm = getattr(self.config, q)
                if sm is not None:
                    cache.setdefault(sm.message, []).append((("system", q), sm))
            self._maps_cache = cache
        return cache.get(name, ())

    def _transmit(self, now: float, t: float) -> None:
        meas = None
        for name in self.codec.sensor_frames() + (self.config.status,):
            due = self._due.get(name, now)
            if now < due:
                continue
            cycle = self.codec.frames[name].cycle_time
            self._due[name] = due + cycle if due + cycle > now else now + cycle
            if self._fault("drop", name, t):
                continue
            if name == self.config.status:
                values = {"State": self.state, "EStop": int(self._fault("estop", "input", t)),
                          "HeartbeatOk": int(self.heartbeat_ok(now)), "RxErrors": min(self.rx_errors, 255)}
            else:
                if meas is None:
                    meas = self.plant.measure()
                values = self._values(name, meas, t)
                if self.keep_log:
                    self.log.append((t, name, dict(values)))
            ctr = self._counters[name]
            counter = ctr.value if self._fault("repeat_counter", name, t) else ctr.next()
            msg = self.codec.message(name, values, counter, timestamp=now,
                                     corrupt_crc=self._fault("corrupt_checksum", name, t))
            self.bus.send(msg, timeout=0.0)
            self.sent[name] = self.sent.get(name, 0) + 1

    # ------------------------------------------------------------------ cycle
    def step(self, now: float) -> int:
        """Receive, integrate the plant up to ``now`` [s], transmit what is due; returns the number of
        plant periods integrated."""
        if self._t0 is None:
            self._t0 = now
        t = now - self._t0
        if self._fault("stop", "all", t):
            return 0
        self._receive(now)
        self._update_openings(now, t)
        target = int(math.floor(t / self.period + 1e-9))
        n = target - self._k
        if n > MAX_CATCH_UP:
            self.timing.overruns += 1
            self._k = target - MAX_CATCH_UP
            n = MAX_CATCH_UP
        cmd = self.plant_command()
        for _ in range(max(n, 0)):
            self.plant.step(cmd, self.period)
        self._k += max(n, 0)
        self.timing.steps += max(n, 0)
        self._transmit(now, t)
        return max(n, 0)

    def run(self, duration: float = math.inf, clock=time.monotonic, stop=lambda: False) -> TimingStats:
        """Real-time loop: step at every period deadline of ``clock`` until ``duration`` [s] or ``stop()``."""
        t0 = clock()
        k = 0
        while not stop():
            deadline = t0 + k * self.period
            now = clock()
            if now < deadline:
                time.sleep(deadline - now)
                now = clock()
            c0 = time.perf_counter()
            self.step(now)
            self.timing.compute.append(time.perf_counter() - c0)
            self.timing.lateness.append(now - deadline)
            if now - t0 >= duration:
                break
            k = max(k + 1, int((clock() - t0) / self.period))   # next deadline not yet passed
        return self.timing


# ---------------------------------------------------------------------------------------- command line
def build_ecu(scenario: Mapping, bus, faults: Sequence[Fault] = (), can_overrides: Mapping | None = None):
    """A SimulatedEcu for a scenario mapping: its plant from ``build_plant``, its CAN mapping from the
    plant's machine file (``can_overrides`` deep-merged), its period from ``rates.control``."""
    from ehm.sim import build
    from ehm.sim.scenario import scenario_from_mapping

    sc = scenario_from_mapping(scenario)
    cfg = load_scenario_can_config(sc.plant, can_overrides)
    with build.section("plant"):
        plant = build.build_plant(sc.plant)
    return SimulatedEcu(cfg, plant, sc.rates.control_period, bus, faults)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m ehm.hardware.ecu", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", required=True, help="scenario YAML (its plant and control rate are used)")
    p.add_argument("--interface", help="python-can interface (default: the machine's can.bus.interface)")
    p.add_argument("--channel", help="bus channel (default: the machine's can.bus.channel)")
    p.add_argument("--can-overrides", default="{}", help="YAML/JSON mapping deep-merged onto the can: section")
    p.add_argument("--duration", type=float, default=math.inf, help="seconds to run (default: until SIGTERM)")
    p.add_argument("--fault", action="append", default=[], help="kind:target@start[-end] (repeatable)")
    p.add_argument("--log", help="write every frame on the bus to this python-can log file (.log/.asc/.blf)")
    p.add_argument("--stats", help="write the timing statistics as JSON to this file at exit")
    p.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority (0 = the normal scheduler)")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    import yaml

    from ehm.config import ConfigError, load_yaml
    from ehm.hardware.link import open_bus
    from ehm.stacks import dump_stacks_on_signal
    from ehm.sim.scenario import deep_merge, resolve_path

    args = _parser().parse_args(argv)
    try:
        scenario = load_yaml(resolve_path(args.scenario))
        overrides = yaml.safe_load(args.can_overrides) or {}
        bus_patch = {k: v for k, v in (("interface", args.interface), ("channel", args.channel)) if v}
        if bus_patch:
            overrides = deep_merge(overrides, {"bus": bus_patch})
        faults = [Fault.parse(f) for f in args.fault]
        from ehm.sim.scenario import scenario_from_mapping

        cfg = load_scenario_can_config(scenario_from_mapping(scenario).plant, overrides)
    except (ConfigError, ValueError) as exc:
        print(f"[ecu] error: {exc}", file=sys.stderr)
        return 2
    if args.fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
        except (PermissionError, OSError) as exc:
            print(f"[ecu] warning: SCHED_FIFO {args.fifo} not permitted ({exc}); normal scheduler", file=sys.stderr)
    bus = open_bus(cfg.bus)
    logger = None
    stopping = {"flag": False}

    def _stop(signum, frame):
        stopping["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    dump_stacks_on_signal()
    try:
        ecu = build_ecu(scenario, bus, faults, overrides)
        if args.log:
            import can

            logger = can.Logger(args.log)
            # every frame the ECU receives, and every frame it sends, in bus order
            orig_send = bus.send

            def send_logged(msg, timeout=None):
                orig_send(msg, timeout)
                logger.on_message_received(msg)

            bus.send = send_logged
            orig_recv = ecu.bus.recv

            def recv_logged(timeout=None):
                m = orig_recv(timeout)
                if m is not None:
                    logger.on_message_received(m)
                return m

            ecu.bus.recv = recv_logged
        print(f"[ecu] ready: {cfg.bus.interface}:{cfg.bus.channel}, plant {tuple(ecu.plant.names)}, "
              f"period {ecu.period * 1e3:.3g} ms, faults {[f'{f.kind}:{f.target}@{f.start}' for f in faults]}",
              flush=True)
        ecu.run(args.duration, stop=lambda: stopping["flag"])
        summary = ecu.timing.summary()
        summary["sent"] = ecu.sent
        summary["rx_errors"] = ecu.rx_errors
        print(f"[ecu] done: {json.dumps(summary)}", flush=True)
        if args.stats:
            with open(args.stats, "w") as fh:
                json.dump(summary, fh, indent=1)
    finally:
        if logger is not None:
            logger.stop()
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
