"""Shipped arm scenarios where the machine's constraints bind (issue 15, items 3 and 4), offline."""

from __future__ import annotations

import numpy as np
import pytest

from ehm.analysis.constraints import constraint_report
from ehm.config import CONFIG_DIR
from ehm.sim import build
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping


def _sc(name, variant, duration):
    data = deep_merge(load_scenario_mapping(CONFIG_DIR / "scenarios" / f"{name}.yaml"), {"duration": duration})
    return scenario_from_mapping(expand_variants(data)[variant])


def test_square_in_8s_reaches_an_asymmetric_bound_without_violations():
    sc = _sc("arm_square_8s", "C1", 3.2)           # the first side (1 s to 3 s)
    r = constraint_report(run_scenario(sc), build.machine_model(sc))
    arm = r["cylinders"]["arm"]
    assert arm["v_max_machine"] != -arm["v_min_machine"]          # asymmetric
    assert max(arm["share_of_v_max"], arm["share_of_v_min"]) >= 0.95
    assert r["violations"] == {"in_force": 0, "machine_velocity": 0, "pump_budget": 0}


@pytest.mark.slow
def test_small_pump_budget_binds_and_holds():
    sc = _sc("arm_square_8s", "C1_pump36", 10.0)   # the whole square: the first side (to 3.2 s) peaks at
    rd = run_scenario(sc)                           # 5.55e-4 m³/s, below the 6.0e-4 budget; a later one binds
    r = constraint_report(rd, build.machine_model(sc), sc.planner.pump_flow_max)
    assert r["pump"]["planned_at_budget_time"] > 0.1                 # the budget acts ...
    assert r["violations"] == {"in_force": 0, "machine_velocity": 0, "pump_budget": 0}   # ... and holds


@pytest.mark.slow
def test_heavy_reach_keeps_the_tipping_reserve():
    sc = _sc("arm_heavy_reach", "C1", 6.0)
    rd = run_scenario(sc)
    model = build.machine_model(sc)
    planned = np.array([model.static_tipping_moment(x) for x in rd.xp])
    assert planned.max() <= -sc.planner.tipping_reserve + 1e-6       # the plan keeps the reserve
    # the machine itself: within 1 % of the reserve (tracking error and dynamics), far from tipping
    assert rd.tipping_moment.max() <= -0.99 * sc.planner.tipping_reserve
    free = _sc("arm_heavy_reach", "C1_unconstrained", 6.0)
    assert run_scenario(free).tipping_moment.max() > 0.0             # without the constraint it tips
