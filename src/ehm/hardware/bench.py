"""Real-time run of the bridge core against the simulated ECU in its own process, with timing statistics.

The ECU (``python -m ehm.hardware.ecu``) and the bridge (this process, a 1 kHz loop on the wall clock
playing the controller's role with an open-loop valve command) talk over the ``ehm_loopback`` bus.
Printed: the ECU's wake-up lateness and overruns, the bridge loop's lateness, and the share of bridge
periods whose newest position sample is at most one / two frame cycles old (stamp age).

    python -m ehm.hardware.bench --duration 10 [--fifo 50] [--json out.json]

Timing numbers depend on the machine's load: compare runs side by side, in one session.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from ehm.config import load_yaml
from ehm.hardware.bridge import CanBridge
from ehm.hardware.config import cylinder_geometries, load_scenario_can_config
from ehm.sim.scenario import resolve_path, scenario_from_mapping

DEFAULT_SCENARIO = "config/scenarios/case1_constrained.yaml"
#: Seconds to wait for the ECU process's ready line.
READY_TIMEOUT = 60.0


def spawn_ecu(scenario: str, channel: str, directory: str, args: Sequence[str] = (), env=None) -> subprocess.Popen:
    """Start the simulated ECU process on the loopback bus and wait for its ready line."""
    e = dict(os.environ if env is None else env)
    e["EHM_CAN_LOOPBACK_DIR"] = directory
    cmd = [sys.executable, "-m", "ehm.hardware.ecu", "--scenario", str(scenario), "--interface", "ehm_loopback",
           "--channel", channel, *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=e)
    t0 = time.monotonic()
    while time.monotonic() - t0 < READY_TIMEOUT:
        line = proc.stdout.readline()
        if line.startswith("[ecu] ready"):
            return proc
        if not line and proc.poll() is not None:
            raise RuntimeError(f"ECU exited ({proc.returncode}): {proc.stderr.read()}")
    proc.kill()
    raise RuntimeError("ECU did not become ready")


def make_bridge(scenario: str, channel: str, overrides: Optional[dict] = None) -> CanBridge:
    """A bridge for the scenario's machine on the loopback ``channel``."""
    from ehm.sim.scenario import deep_merge

    sc = scenario_from_mapping(load_yaml(resolve_path(scenario)))
    ov = deep_merge({"bus": {"interface": "ehm_loopback", "channel": channel}}, overrides or {})
    cfg = load_scenario_can_config(sc.plant, ov)
    geo = cylinder_geometries(sc.plant, cfg.names)
    return CanBridge(cfg, [g.head_area for g in geo], [g.rod_area for g in geo], [g.stroke for g in geo])


def run_realtime(bridge: CanBridge, duration: float, command: Callable[[float], Optional[Sequence[float]]],
                 period: float = 0.001, stop: Callable[[], bool] = lambda: False) -> dict:
    """Drive ``bridge.update`` every ``period`` [s] of wall time for ``duration`` [s]; ``command(t)`` gives
    the valve command (None: none sent). Returns timing statistics and the per-period sample ages.

    The garbage collector is off during the loop (collected and frozen before it): a full collection
    of a large process takes tens of milliseconds, longer than the ECU's heartbeat timeout (40 ms)."""
    import gc

    gc.collect()
    gc.freeze()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _run_realtime(bridge, duration, command, period, stop)
    finally:
        if was_enabled:
            gc.enable()
        gc.unfreeze()


def _run_realtime(bridge, duration, command, period, stop) -> dict:
    names = list(bridge.names)
    mode = bridge.config.command_mode
    pos_frame = bridge.config.cylinders[0].position.message
    cycle = bridge.codec.frames[pos_frame].cycle_time
    t0 = time.monotonic()
    k = 0
    lateness, ages, live = [], [], []
    last_pos_stamp_local = -math.inf
    seen = []
    bridge.on_sample.append(lambda smp: seen.append(1) if smp.frame == pos_frame else None)
    while True:
        deadline = t0 + k * period
        now = time.monotonic()
        if now < deadline:
            time.sleep(deadline - now)
            now = time.monotonic()
        t = now - t0
        if t >= duration or stop():
            break
        u = command(t)
        if u is not None:
            bridge.set_command(names, u, mode, now)
        seen.clear()
        bridge.update(now)
        if seen:
            last_pos_stamp_local = now
        lateness.append(now - deadline)
        ages.append(now - last_pos_stamp_local)
        live.append(bridge.valves_live)
        k = max(k + 1, int((time.monotonic() - t0) / period))
    lat = np.asarray(lateness) * 1e3
    age = np.asarray(ages)
    q = (lambda a, p: float(np.percentile(a, p)) if a.size else math.nan)
    return {"periods": int(lat.size), "lateness_ms": {"p50": q(lat, 50), "p99": q(lat, 99), "p99.9": q(lat, 99.9),
                                                       "max": float(lat.max()) if lat.size else math.nan},
            "fresh_1_cycle": float(np.mean(age <= cycle + 1e-4)) if age.size else math.nan,
            "fresh_2_cycles": float(np.mean(age <= 2 * cycle + 1e-4)) if age.size else math.nan,
            "live_share": float(np.mean(live)) if live else math.nan, "cycle_ms": cycle * 1e3}


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ehm.hardware.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=DEFAULT_SCENARIO)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority for the ECU (0: normal scheduler)")
    p.add_argument("--json", help="write the results to this file")
    a = p.parse_args(argv)
    channel = f"bench-{os.getpid()}"
    with tempfile.TemporaryDirectory() as d:
        os.environ["EHM_CAN_LOOPBACK_DIR"] = d
        stats_file = str(Path(d) / "ecu.json")
        ecu = spawn_ecu(a.scenario, channel, d, ["--duration", str(a.duration + 2.0), "--stats", stats_file,
                                                 "--fifo", str(a.fifo)])
        bridge = make_bridge(a.scenario, channel)
        n = len(bridge.names)
        try:
            # open loop: 0.2 out for half of each 2 s, then 0.2 in (the rig stays inside its stroke)
            res = run_realtime(bridge, a.duration, lambda t: [0.2 if (t % 2.0) < 1.0 else -0.2] * n
                               if bridge.config.command_mode == "spool" else [0.0] * n)
            res["transitions"] = [(round(tr.time - bridge.safety.transitions[0].time, 4), tr.new.name, tr.reason)
                                  for tr in bridge.safety.transitions]
        finally:
            bridge.close()
            ecu.terminate()
            out, err = ecu.communicate(timeout=30)
        ecu_stats = json.loads(Path(stats_file).read_text()) if Path(stats_file).exists() else {"error": err}
    result = {"bridge": res, "ecu": ecu_stats, "load_average": os.getloadavg()}
    print(f"{'':24s}{'p50':>8s}{'p99':>8s}{'p99.9':>8s}{'max':>8s}  [ms]")
    for name, s in (("ECU wake-up lateness", ecu_stats.get("lateness_ms", {})), ("bridge loop lateness", res["lateness_ms"])):
        print(f"{name:24s}" + "".join(f"{s.get(k, math.nan):8.3f}" for k in ("p50", "p99", "p99.9", "max")))
    print(f"ECU: {ecu_stats.get('steps')} plant steps, {ecu_stats.get('overruns')} overruns (> {20} periods late)")
    print(f"bridge periods with a position sample <= 1 cycle old: {res['fresh_1_cycle']:.2%}, "
          f"<= 2 cycles: {res['fresh_2_cycles']:.2%}; valves live {res['live_share']:.2%}")
    for tr in res.get("transitions", []):
        print(f"bridge at {tr[0]:8.4f} s: {tr[1]} ({tr[2]})")
    print(f"load average {result['load_average']}")
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())


# ------------------------------------------------------------------------ case 1 over CAN vs direct
OVER_CAN_SCENARIO = "config/scenarios/case1_over_can.yaml"
DIRECT_SCENARIO = "config/scenarios/case1_constrained.yaml"


def bridge_timing(log_path) -> dict:
    """The timing statistics the bridge node logs at the end of its run (``TIMING_PREFIX`` line), or {}."""
    prefix = "EHM_CAN_TIMING "      # ehm.nodes.can_bridge.TIMING_PREFIX (no ROS import here)
    try:
        text = Path(log_path).read_text(errors="replace")
    except OSError:
        return {}
    for line in reversed(text.splitlines()):
        i = line.find(prefix)
        if i >= 0:
            return json.loads(line[i + len(prefix):])
    return {}


def compare_runs(out: str | Path, duration: Optional[float] = None, timeout: float = 300.0) -> dict:
    """Case 1 in real time twice through ``scripts/run.py``'s runner: directly (the actuation node's plant)
    and over CAN (bridge node + simulated ECU). Returns per run the RMS and max of x − x_p [m], whether it
    completed, and for the CAN run the bridge's timing (share of fresh 1 kHz periods)."""
    from ehm.analysis.bagdata import load_run
    from ehm.analysis.metrics import run_metrics
    from ehm.runner import GraphRun
    from ehm.sim.scenario import deep_merge

    res = {}
    for name, path, patch in (("direct", DIRECT_SCENARIO, {"mode": "realtime"}), ("can", OVER_CAN_SCENARIO, {})):
        mapping = deep_merge(load_yaml(resolve_path(path)), {**patch, **({"duration": duration} if duration else {})})
        g = GraphRun(name, mapping, Path(out) / name)
        r = g.run(timeout=timeout, show_progress=False)
        entry = {"ok": r.ok, "died": r.died, "wall_time": r.wall_time}
        if r.ok:
            m = run_metrics(load_run(r.bag))["cylinders"]["cylinder"]
            entry.update(rms=m["rms_x_minus_xp"], max=m["max_x_minus_xp"], final=m["final_abs_x_minus_xp"])
        if name == "can":
            entry["timing"] = bridge_timing(Path(out) / name / "logs" / "actuation.log")
        res[name] = entry
    if res["direct"].get("rms") and res["can"].get("rms") is not None:
        res["rms_ratio"] = res["can"]["rms"] / res["direct"]["rms"]
    return res
