"""Shared set-up of the CAN hardware tests: a bridge and a simulated ECU on one bus.

``CanRig`` runs both in this process on a python-can ``virtual`` channel of its own, driven by a synthetic
clock (``step``/``run``): the timing is exact and independent of machine load, so these tests run in the
parallel workers. Tests that run on the wall clock (the ECU in its own process) are marked
``realtime``; those among them that assert a wall-clock latency are also marked ``serial`` and are
skipped inside parallel (xdist) workers, where the other worker's load decides the latency. Both get the
``timing`` marker, so scripts/test.sh runs them in its serial phase, beside no other worker.
"""

from __future__ import annotations

import itertools
import os

import pytest

from ehm.config import load_yaml
from ehm.hardware.bridge import CanBridge
from ehm.hardware.config import cylinder_geometries, load_scenario_can_config
from ehm.hardware.ecu import build_ecu
from ehm.hardware.link import open_bus
from ehm.sim.scenario import deep_merge, scenario_from_mapping

RIG_SCENARIO = "config/scenarios/case1_constrained.yaml"
ARM_SCENARIO = "config/scenarios/arm_square.yaml"
_channels = itertools.count()


def pytest_configure(config):
    config.addinivalue_line("markers", "realtime: runs on the wall clock (also marked timing: serial phase)")
    config.addinivalue_line("markers", "serial: asserts a wall-clock latency; skipped in parallel workers")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if "realtime" in item.keywords or "serial" in item.keywords:
            item.add_marker(pytest.mark.timing)
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    skip = pytest.mark.skip(reason="asserts a wall-clock latency: runs in the serial (timing) phase of "
                                   "scripts/test.sh, or alone with -m timing -n 0")
    for item in items:
        if "serial" in item.keywords:
            item.add_marker(skip)


def unique_channel(prefix: str = "t") -> str:
    return f"{prefix}-{os.getpid()}-{next(_channels)}"


class CanRig:
    """Bridge + ECU on one virtual channel with a synthetic clock of period ``dt`` [s]."""

    def __init__(self, scenario=RIG_SCENARIO, faults=(), can_overrides=None, dt=0.001, bus_factory=None):
        self.scenario = load_yaml(scenario) if isinstance(scenario, str) else scenario
        sc = scenario_from_mapping(self.scenario)
        ov = deep_merge({"bus": {"interface": "virtual", "channel": unique_channel()}}, can_overrides or {})
        self.config = load_scenario_can_config(sc.plant, ov)
        geo = cylinder_geometries(sc.plant, self.config.names)
        self.geometry = geo
        self.ecu_bus = open_bus(self.config.bus)
        self.ecu = build_ecu(self.scenario, self.ecu_bus, faults, ov)
        self.ecu.keep_log = True
        kw = {"bus_factory": bus_factory} if bus_factory else {}
        self.bridge = CanBridge(self.config, [g.head_area for g in geo], [g.rod_area for g in geo],
                                [g.stroke for g in geo], codec=self.ecu.codec, **kw)
        self.dt = dt
        self.t = 0.0
        self.k = 0
        self.command = None          # (values, mode) sent to the bridge every step, or None
        self.history = []            # (t, state, live, opening, ecu openings) per step
        self.ecu_running = True

    def step(self):
        self.t = self.k * self.dt
        if self.ecu_running:
            self.ecu.step(self.t)
        if self.command is not None:
            values, mode = self.command
            self.bridge.set_command(list(self.config.names), values, mode, self.t)
        st = self.bridge.update(self.t)
        self.history.append((self.t, st.state, st.valves_live, self.bridge.valve_openings().copy(),
                             self.ecu.openings.copy()))
        self.k += 1
        return st

    def run(self, duration: float):
        n = int(round(duration / self.dt))
        for _ in range(n):
            self.step()

    def run_until(self, predicate, timeout: float):
        """Step until ``predicate()``; returns the time it took [s] (AssertionError after ``timeout``)."""
        t0 = self.t
        n = int(round(timeout / self.dt))
        for _ in range(n):
            self.step()
            if predicate():
                return self.t - t0
        raise AssertionError(f"condition not reached within {timeout} s (bridge {self.bridge.state.name})")

    def close(self):
        self.bridge.close()
        self.ecu_bus.shutdown()


@pytest.fixture
def make_rig():
    rigs = []

    def factory(**kw):
        r = CanRig(**kw)
        rigs.append(r)
        return r

    yield factory
    for r in rigs:
        r.close()
