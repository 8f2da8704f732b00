"""Real nodes spun in-process on the lockstep graph: the recorded /ehm/cylinder_states equal the offline
loop's bit for bit, repeated runs give identical bag payloads, and every topic of the contract is there."""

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


def _run(name: str, variant: str | None, duration: float):
    data = deep_merge(load_scenario_mapping(SCEN / f"{name}.yaml"), {"duration": duration})
    runs = expand_variants(data)
    return runs[variant or next(iter(runs))]


def _payloads(bag: Path):
    from rosbags.highlevel import AnyReader

    from ehm.bag import typestore

    with AnyReader([bag], default_typestore=typestore()) as r:
        return [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]


@pytest.mark.parametrize("name, variant, duration", [
    ("case1_constrained", None, 1.0),
    ("case2_disturbance", "C2", 2.3),     # includes the 1 kN step at 2 s
])
def test_graph_equals_offline_loop(tmp_path, name, variant, duration):
    mapping = _run(name, variant, duration)
    assert run_inprocess(mapping, tmp_path / "bag", timeout=120)
    rd = load_run(tmp_path / "bag")
    off = run_scenario(scenario_from_mapping(mapping))
    assert rd.t.shape == off.t.shape and np.array_equal(rd.t, off.t)
    for field in ("x", "v", "p_head", "p_rod"):
        assert np.max(np.abs(getattr(rd, field) - getattr(off, field))) <= 1e-9, field
        assert np.array_equal(getattr(rd, field), getattr(off, field)), f"{field} not bit-identical"
    assert np.array_equal(rd.xp, off.xp) and np.array_equal(rd.xd, off.xd)
    assert np.array_equal(rd.command, off.command)
    topics = {t for t, _, _, _ in read_messages(tmp_path / "bag")}
    assert {"/clock", "/ehm/setpoints", "/ehm/planned", "/ehm/valve_commands", "/ehm/cylinder_states",
            "/ehm/hydraulics", "/ehm/controller_state"} <= topics


def test_repeated_runs_give_identical_payloads(tmp_path):
    mapping = _run("case1_constrained", None, 0.6)
    assert run_inprocess(mapping, tmp_path / "a", timeout=120)
    assert run_inprocess(mapping, tmp_path / "b", timeout=120)
    a, b = _payloads(tmp_path / "a"), _payloads(tmp_path / "b")
    assert len(a) == len(b) > 0
    assert sorted(a) == sorted(b)
