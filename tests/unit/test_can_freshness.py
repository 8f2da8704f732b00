"""Freshness of the sensor data at the control rate (ehm.hardware.freshness) and the run-over-CAN helpers
(ehm.hardware.launch, the scenario's actuation section). Synthetic clocks: exact, load-independent."""

from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from ehm.config import ConfigError, load_yaml
from ehm.hardware.freshness import FreshnessMeter
from ehm.hardware.launch import (bridge_for_scenario, ecu_command, fifo_permitted, role_module, run_environment,
                                 scenario_can_config)
from ehm.sim.scenario import deep_merge, resolve_path, scenario_from_mapping

DT = 1e-3
OVER_CAN = "config/scenarios/case1_over_can.yaml"
CASE1 = "config/scenarios/case1_constrained.yaml"


def test_aligned_loops_are_always_fresh():
    m = FreshnessMeter(DT, DT)
    m.begin(0.0)
    for k in range(1000):
        m.update(k * DT + 3e-4, True)       # one frame per period, every period
    s = m.summary(until=1.0)
    assert s["periods"] == 1000 and s["fresh"] == 1.0 and s["skipped"] == 0.0


def test_a_frame_every_other_period_is_fresh_only_within_one_cycle():
    m = FreshnessMeter(DT, DT)
    m.begin(0.0)
    for k in range(1000):
        m.update(k * DT, k % 3 == 0)        # frames every 3 ms: ages 0, 1, 2 ms -> 2 of 3 periods fresh
    assert m.summary(until=1.0)["fresh"] == pytest.approx(2 / 3, abs=2e-3)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=999), min_size=1, max_size=50, unique=True))
def test_skipped_periods_count_against_freshness(skipped):
    m = FreshnessMeter(DT, DT)
    m.begin(0.0)
    for k in range(1000):
        if k not in skipped:
            m.update(k * DT + 1e-5, True)
    s = m.summary(until=1.0)
    assert s["skipped"] == pytest.approx(len(skipped) / 1000)
    assert s["fresh"] == pytest.approx(1 - len(skipped) / 1000)


def test_updates_before_the_start_do_not_count_and_lateness_is_measured():
    m = FreshnessMeter(DT, DT)
    m.update(-0.5, True)
    m.begin(0.0)
    for k in range(10):
        m.update(k * DT + 2e-4, True)
    s = m.summary(until=0.010)
    assert s["periods"] == 10 and s["fresh"] == 1.0
    assert s["lateness_ms"]["p50"] == pytest.approx(0.2) and s["lateness_ms"]["max"] == pytest.approx(0.2)
    with pytest.raises(ValueError):
        FreshnessMeter(0.0, DT)


def test_over_can_scenario_is_case1_in_real_time():
    a, b = load_yaml(resolve_path(OVER_CAN)), load_yaml(resolve_path(CASE1))
    differ = {"name", "description", "mode", "actuation", "controller"}
    assert {k: v for k, v in a.items() if k not in differ} == {k: v for k, v in b.items() if k not in differ}
    # the controller: case 1's, with the one gain the bus's two extra periods of loop delay need lowered
    assert a["controller"] == {**b["controller"], "overrides": {"k3": 20.0}}
    sc = scenario_from_mapping(a)
    assert sc.mode == "realtime" and sc.actuation.kind == "can" and sc.actuation.ecu == "simulated"
    cfg = scenario_can_config(sc)
    assert cfg.bus.interface == "ehm_loopback"                 # the scenario's patch of the machine's can:
    assert cfg.sections[0].current_min == 300.0                # the rest is the machine file's
    assert role_module("actuation", sc) == "can_bridge" and role_module("controller", sc) == "controller"
    assert role_module("actuation", scenario_from_mapping(b)) == "actuation"


def test_over_can_needs_real_time_and_a_valid_fifo_priority():
    a = load_yaml(resolve_path(OVER_CAN))
    with pytest.raises(ConfigError, match="realtime"):
        scenario_from_mapping(deep_merge(a, {"mode": "sim"}))
    with pytest.raises(ConfigError, match="ecu_fifo"):
        scenario_from_mapping(deep_merge(a, {"actuation": {"ecu_fifo": 120}}))
    with pytest.raises(ConfigError, match="actuation.kind"):
        scenario_from_mapping(deep_merge(a, {"actuation": {"kind": "ethercat"}}))


def test_ecu_command_and_environment(tmp_path):
    sc = scenario_from_mapping(load_yaml(resolve_path(OVER_CAN)))
    cmd = ecu_command("python", tmp_path / "scenario.yaml", sc)
    assert cmd[:3] == ["python", "-m", "ehm.hardware.ecu"]
    assert cmd[cmd.index("--fifo") + 1] == "50"
    assert '"channel": "case1"' in cmd[cmd.index("--can-overrides") + 1]
    assert run_environment(sc, tmp_path) == {"EHM_CAN_LOOPBACK_DIR": str(tmp_path / "can")}
    machine = scenario_from_mapping(deep_merge(load_yaml(resolve_path(OVER_CAN)),
                                               {"actuation": {"can": {"bus": {"interface": "socketcan"}}}}))
    assert run_environment(machine, tmp_path) == {}
    assert run_environment(scenario_from_mapping(load_yaml(resolve_path(CASE1))), tmp_path) == {}


def test_bridge_for_scenario_has_the_machines_geometry():
    sc = scenario_from_mapping(load_yaml(resolve_path(OVER_CAN)))
    made = []
    b = bridge_for_scenario(sc, bus_factory=lambda p: made.append(p))
    assert b.names == ("cylinder",) and b.decoder.head_area[0] > b.decoder.rod_area[0] > 0
    assert b.safety.strokes == (0.5,) and not made          # the bus opens at the first update only


def test_fifo_permission_is_what_chrt_finds():
    import shutil
    import subprocess

    assert fifo_permitted(0) == (True, "")
    ok, why = fifo_permitted(10)
    assert ok == (why == "")
    chrt = shutil.which("chrt")
    if chrt:
        assert ok == (subprocess.run([chrt, "-f", "10", "true"], capture_output=True).returncode == 0)


def test_over_can_refuses_the_single_process_graph():
    from ehm.nodes.inprocess import build_graph

    with pytest.raises(ValueError, match="single-process"):
        build_graph(load_yaml(resolve_path(OVER_CAN)))
