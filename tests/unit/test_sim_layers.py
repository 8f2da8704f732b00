"""The tick layers shared by the nodes and the offline loop, and scenario validation."""

from __future__ import annotations

import numpy as np
import pytest

from ehm.command import Setpoint
from ehm.config import ConfigError
from ehm.planning import NonlinearFilterPlanner
from ehm.sim.layers import PlanningLayer, tick_time
from ehm.sim.scenario import Rates, deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping
from ehm.signals import CylinderMeasurement

SCEN = "config/scenarios/case1_constrained.yaml"


def _track_parabola(hold: str, a: float = 0.4, v0: float = 0.01, T_cmd: float = 0.05, T_plan: float = 0.01,
                    duration: float = 1.5):
    """Setpoints of x_d = v0 t + a t²/2 at 20 Hz; planner at 100 Hz with ample bounds. Returns x_p − x_d."""
    planner = NonlinearFilterPlanner(T_plan, -1.0, 1.0, -5.0, 5.0)
    layer = PlanningLayer(planner, ("c",), hold, T_cmd)
    layer.reset(CylinderMeasurement([0.0], [v0], [0.0], [0.0]))
    errs = []
    every = round(T_cmd / T_plan)
    for i in range(round(duration / T_plan)):
        t = i * T_plan
        if i % every == 0:
            layer.set_setpoint(t, Setpoint(("c",), [v0 * t + 0.5 * a * t * t], [v0 + a * t]))
        s = layer.tick(t)
        errs.append(s.position[0] - (v0 * t + 0.5 * a * t * t))
    return np.array(errs)


def test_second_order_hold_tracks_a_constant_acceleration_reference_exactly():
    e_soh = _track_parabola("soh")
    e_foh = _track_parabola("foh")
    # soh's extrapolation is exact for a parabola once the acceleration estimate exists (from the 2nd setpoint)
    assert np.max(np.abs(e_soh[50:])) < 1e-9
    # foh misses by up to a·T_cmd²/2 = 0.5 mm just before each new setpoint, and the planner keeps correcting
    assert np.max(np.abs(e_foh[50:])) > 1e-4


def test_zero_order_hold_gives_the_planner_still_targets():
    planner = NonlinearFilterPlanner(0.01, -1.0, 1.0, -5.0, 5.0)
    layer = PlanningLayer(planner, ("c",), "zoh", 0.05)
    layer.reset(CylinderMeasurement([0.0], [0.0], [0.0], [0.0]))
    layer.set_setpoint(0.0, Setpoint(("c",), [0.1], [0.3]))
    x, v, a = layer.reference(0.04)
    assert x[0] == 0.1 and v[0] == 0.0 and a[0] == 0.0


def test_tick_time_is_exact_nanoseconds():
    assert tick_time(1999, 1_000_000) == 1.999
    assert tick_time(3, 1_000_000) == 3_000_000 / 1e9


@pytest.mark.parametrize("patch, key", [
    ({"rates": {"planner": 300.0}}, "rates"),                       # 1000/300 not an integer
    ({"plant": {"initial_pose": [1.0, 1.0, 1.0]}}, "plant"),        # both initial_position and pose
    ({"plant": {"kind": "crane"}}, "plant.kind"),
    ({"controller": {"kind": "mpc"}}, "controller.kind"),
    ({"duration": -1.0}, ""),
    ({"command": {"reference_hold": "cubic"}}, "command.reference_hold"),
    ({"planner": {"v_max": "fast"}}, "planner.v_max"),
])
def test_invalid_scenarios_name_the_key(patch, key):
    data = deep_merge(load_scenario_mapping(SCEN), patch)
    with pytest.raises(ConfigError) as exc:
        scenario_from_mapping(data)
    assert exc.value.key == key


def test_rates_ratios():
    r = Rates(1000.0, 100.0, 20.0)
    assert (r.planner_every, r.command_every) == (10, 50)
    with pytest.raises(ValueError):
        Rates(1000.0, 100.0, 30.0).validate()


def test_variants_expand_into_full_runs():
    runs = expand_variants(load_scenario_mapping("config/scenarios/case2_disturbance.yaml"))
    assert set(runs) == {"C1", "C2"}
    assert runs["C1"]["controller"]["kind"] == "arc" and runs["C2"]["controller"]["kind"] == "drc"
    assert "variants" not in runs["C1"]
    assert runs["C1"]["plant"] == runs["C2"]["plant"]
