"""The simulated ECU in its own process (python -m ehm.hardware.ecu) on the loopback bus, driven by the
bridge core in real time playing the controller's role. Wall-clock dependent: marked ``realtime``.

Physical oracle: at a constant opening the rod speed is a function of the time since the command started
(the ECU integrates the plant with the scenario's fixed period), so each decoded speed must equal an offline
run of the same plant at the same time since the start (1 % margin on the window's mean). The rig "as built"
(heavier, more friction and leakage) is still settling in the window (its speed falls by 0.75 % over it):
the comparison is time-aligned, and its premise is that an uncertainty of the command's start of
START_UNCERTAINTY (the ECU's receive latency, a few periods) moves the offline window's mean speed by < 0.1 %;
the rest of the margin covers the DBC's 0.1 mm/s resolution. That test checks
the data path, not the watchdogs: it widens the timeouts tenfold so that a scheduling stall of this process
on a loaded machine is not a fault. The killed-ECU test asserts the real latency with the shipped
timeouts (``serial``).
"""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest

from ehm.config import load_yaml
from ehm.hardware.bench import make_bridge, run_realtime, spawn_ecu
from ehm.hardware.safety import BridgeState
from ehm.sim import build
from ehm.sim.scenario import scenario_from_mapping
from conftest import RIG_SCENARIO, unique_channel

pytestmark = pytest.mark.realtime
U = 0.25
#: Timeouts ten times the shipped ones (data-path test only).
WIDE = {"timeouts": {"command": 0.5, "sensor": 0.2, "ecu_status": 0.4, "heartbeat": 0.4}}
#: Window of the speed comparison [s after the command started].
WINDOW = (0.35, 0.55)
#: Uncertainty [s] of when the ECU applied the command relative to the bridge's "valves live" (20 periods).
START_UNCERTAINTY = 0.02


def offline_speed():
    """(t [s] since the command started, rod speed [m/s]) of an offline run of the plant up to the window's end."""
    sc = scenario_from_mapping(load_yaml(RIG_SCENARIO))
    plant = build.build_plant(sc.plant)
    dt = sc.rates.control_period
    t, v = [], []
    for k in range(int((WINDOW[1] + START_UNCERTAINTY) / dt) + 1):
        plant.step([U], dt)
        t.append((k + 1) * dt)
        v.append(plant.true_state().velocity)
    t, v = np.array(t), np.array(v)
    mean = float(np.mean(v[(t >= WINDOW[0]) & (t <= WINDOW[1])]))
    for shift in (-START_UNCERTAINTY, START_UNCERTAINTY):   # the premise of the time-aligned oracle
        shifted = np.mean(v[(t >= WINDOW[0] + shift) & (t <= WINDOW[1] + shift)])
        assert abs(shifted - mean) < 1e-3 * abs(mean), (shift, shifted, mean)
    return t, v


@pytest.fixture
def ecu_process(tmp_path, monkeypatch):
    monkeypatch.setenv("EHM_CAN_LOOPBACK_DIR", str(tmp_path))
    channel = unique_channel("ecu")
    procs = []

    def start(*args):
        p = spawn_ecu(RIG_SCENARIO, channel, str(tmp_path), list(args))
        procs.append(p)
        return p

    yield channel, start
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=30)


class Phases:
    """Open-loop script of one continuous real-time run: neutral until the valves are live, then ``u``;
    ``on_live(t)`` runs once when they first are; stops ``hold`` seconds after that."""

    def __init__(self, bridge, u, hold, on_live=None):
        self.bridge, self.u, self.hold, self.on_live = bridge, u, hold, on_live
        self.t_live = None
        self.wall_live = None
        self._mono_live = None

    def command(self, t):
        if self.t_live is None and self.bridge.valves_live:
            self.t_live, self.wall_live = t, time.time()
            if self.on_live:
                self.on_live(t)
        return [0.0] if self.t_live is None else [self.u]

    def stop(self):
        if self.t_live is None:
            return False
        if self._mono_live is None:
            self._mono_live = time.monotonic()
        return time.monotonic() - self._mono_live >= self.hold


def test_ecu_process_moves_the_plant_and_sensors_decode(ecu_process, tmp_path):
    channel, start = ecu_process
    proc = start("--duration", "30", "--stats", str(tmp_path / "stats.json"), "--can-overrides", json.dumps(WIDE))
    bridge = make_bridge(RIG_SCENARIO, channel, WIDE)
    ph = Phases(bridge, U, WINDOW[1] + 0.05)
    try:
        res = run_realtime(bridge, 5.0, ph.command, stop=ph.stop)
        assert ph.t_live is not None, [str(d) for d in bridge.diagnostics()]
        assert bridge.valves_live, bridge.safety.transitions
        samples = [s for s in bridge.samples if s.frame == "Position_Cylinder"]
        m = bridge.measurement()
    finally:
        bridge.close()
    x0 = next(s.measurement.position[0] for s in samples if s.stamp >= ph.wall_live)
    window = [s for s in samples if WINDOW[0] + 0.01 <= s.stamp - ph.wall_live <= WINDOW[1]]
    speeds = [s.measurement.velocity[0] for s in window]
    assert len(speeds) >= 10        # 200 at 1 kHz; a starved ECU sends fewer frames, the speed stays exact
    t_off, v_off = offline_speed()
    expected = np.interp([s.stamp - ph.wall_live for s in window], t_off, v_off)
    assert np.mean(speeds) == pytest.approx(float(np.mean(expected)), rel=0.01)
    assert m.position[0] - x0 > 0.5 * np.mean(speeds) * WINDOW[1]      # it moved out
    assert 1.0e5 < m.head_pressure[0] < 1.0e7 and np.isfinite(m.rod_pressure[0])
    assert m.supply_pressure == pytest.approx(1e7, abs=600)
    assert res["live_share"] > 0
    proc.send_signal(signal.SIGUSR1)    # the runner's request for its stacks (ehm.stacks): written, goes on
    time.sleep(0.3)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "most recent call first" in err and "ehm/hardware/ecu.py" in err, err[-2000:]
    assert '"rx_errors": 0' in out and (tmp_path / "stats.json").exists()


@pytest.mark.serial
def test_killed_ecu_gives_neutral_and_a_diagnostic(ecu_process):
    channel, start = ecu_process
    proc = start("--duration", "30")
    bridge = make_bridge(RIG_SCENARIO, channel)
    kill = {}

    def on_live(t):
        proc.kill()
        kill["t"] = time.monotonic()

    ph = Phases(bridge, 0.1, 0.5, on_live)
    seen = {}

    def stop():
        if kill and not bridge.valves_live and "t" not in seen:
            seen["t"] = time.monotonic()
        return ph.stop() or "t" in seen

    try:
        run_realtime(bridge, 5.0, ph.command, stop=stop)
        assert kill, "never enabled"
        dt = seen["t"] - kill["t"]
        # detection at timeouts.sensor (20 ms) after the last frame; the rest of one command timeout
        # (30 ms) is the margin for this process's scheduling latency
        assert dt <= bridge.config.timeouts.command
        assert bridge.state == BridgeState.FAULT and bridge.neutral_sent()
        assert any("late" in str(d) for d in bridge.diagnostics())
    finally:
        bridge.close()
