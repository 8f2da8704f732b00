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


# slow (out of the default run): the real-time arm graph is not reliable yet on this 2-core machine: in one
# of three serial-phase runs (own processes, real-time profile) the plan had moved 1 mm of the leg's 40 mm
# after 2.5 s, in another (one process) the arm cylinder travelled 72 % more than planned (issue 14)
@pytest.mark.slow
@pytest.mark.timing          # a real-time graph on the wall clock
def test_downstream_arm_in_real_time_follows_the_plan(tmp_path):
    """Realtime mode (the graph as scripts/run.py starts it): the velocity commands are taken by the actuation node and the arm
    follows the first leg of the square. Margin: on this shared 2-core machine the real-time graph loses
    periods (measured RMS(x − x_p) 0.3 / 2.9–3.7 / 1.7 mm for this variant, 1.7–10 / 17–28 / 6–13 mm for the
    upstream arm_square C1 in the same conditions; the real-time path is issue 14's), so the test asks what the
    velocity interface must give whatever the timing: every command in mode "velocity", and each cylinder's
    travel over the run within 50 % of the planned travel, in its direction (the leg moves the arm cylinder
    by about 40 mm)."""
    data = deep_merge(load_scenario_mapping(SCEN / "arm_square_downstream.yaml"), {"duration": 2.5, "mode": "realtime"})
    mapping = expand_variants(data)["C1_downstream"]
    from ehm.runner import GraphRun

    # the nodes in their own processes with the real-time profile, as scripts/run.py runs them
    res = GraphRun("downstream_rt", mapping, tmp_path / "run", description=False).run(timeout=120, show_progress=False)
    assert res.ok, res
    rd = load_run(res.bag)
    modes = {msg.mode for _, _, _, msg in read_messages(res.bag, topics={"/ehm/valve_commands"})}
    assert modes == {"velocity"}
    planned = rd.planned_at(rd.t)
    travel, planned_travel = rd.x[-1] - rd.x[0], planned[-1] - planned[0]
    assert np.max(np.abs(planned_travel)) > 0.02, planned_travel
    for i in range(rd.n):
        if abs(planned_travel[i]) > 5e-3:
            assert abs(travel[i] - planned_travel[i]) < 0.5 * abs(planned_travel[i]), (i, travel, planned_travel)
