"""The planner node with the machine-derived bounds (issue 15): lockstep graph = offline loop bit for bit
(the planner is fed the same hydraulic state in both), the bounds in force published on /ehm/planned,
and the live limit parameters in real time (validated, applied, never loosening the machine's bounds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.nodes.inprocess import run_inprocess
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def _run(name: str, variant: str, duration: float, patch=None):
    data = deep_merge(load_scenario_mapping(SCEN / f"{name}.yaml"), {"duration": duration})
    m = expand_variants(data)[variant]
    return deep_merge(m, patch or {})


@pytest.mark.parametrize("variant", ["C1_pump36", "C1_jerk"])
def test_machine_bounds_graph_equals_offline_loop(tmp_path, variant):
    mapping = _run("arm_square_8s", variant, 1.6)      # the first side starts at t = 1 s
    assert run_inprocess(mapping, tmp_path / "bag", timeout=240)
    rd = load_run(tmp_path / "bag")
    off = run_scenario(scenario_from_mapping(mapping))
    for field in ("x", "v", "p_head", "p_rod", "xp", "vp", "ap", "v_min", "v_max", "a_min", "a_max"):
        assert np.array_equal(getattr(rd, field), getattr(off, field)), f"{field} not bit-identical"
    # the bounds published are the machine's (the sections' asymmetric velocity bounds, below the caps)
    from ehm.sim.build import machine_model
    vmin, vmax = machine_model(scenario_from_mapping(mapping)).velocity_bounds()
    assert np.all(rd.v_max <= vmax) and np.all(rd.v_min >= vmin)
    assert np.any(rd.v_max == vmax) and np.any(rd.v_min == vmin)
