"""The downstream-compensated arm case (config/scenarios/arm_square_downstream.yaml, command mode "velocity")
on the lockstep ROS graph equals the offline loop bit for bit: the velocity command travels in the
ValveCommand's mode string, the actuation node takes it because its plant's command mode is "velocity"."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.bag import read_messages
from ehm.nodes.inprocess import run_inprocess
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def test_downstream_arm_graph_equals_offline_loop(tmp_path):
    data = deep_merge(load_scenario_mapping(SCEN / "arm_square_downstream.yaml"), {"duration": 1.6})
    mapping = expand_variants(data)["C1_downstream"]   # the first leg of the square starts at t = 1 s
    assert run_inprocess(mapping, tmp_path / "bag", timeout=180)
    rd = load_run(tmp_path / "bag")
    off = run_scenario(scenario_from_mapping(mapping))
    assert rd.t.shape == off.t.shape
    for field in ("x", "v", "p_head", "p_rod", "command"):
        assert np.array_equal(getattr(rd, field), getattr(off, field)), f"{field} not bit-identical"
    assert np.max(np.abs(off.v[-1])) > 1e-3                # the square's first leg is under way
    modes = {msg.mode for _, _, _, msg in read_messages(tmp_path / "bag", topics={"/ehm/valve_commands"})}
    assert modes == {"velocity"}
