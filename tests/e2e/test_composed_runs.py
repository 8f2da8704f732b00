"""Composed nodes (issue 14, item 2): ``scripts/run.py --compose controller,actuation`` runs those two layer
nodes in one process on one executor (ehm.nodes.container), each still a node of its own. Lockstep: the
recorded run equals the offline loop bit for bit, as the separate-process graph does. Real time: the run
completes on the wall clock with its period record, the composed process's log holds both nodes, and the
lifecycle manager activated both. Groups that cannot run are refused before anything starts."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.nodes.container import check_group
from ehm.realtime.periods import load_stats
from ehm.runner import GraphRun, node_env
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, load_scenario_mapping, scenario_from_mapping

pytestmark = [pytest.mark.e2e, pytest.mark.ros]
ROOT = Path(__file__).resolve().parents[2]
PY = str(ROOT / ".venv" / "bin" / "python")
CASE1 = ROOT / "config" / "scenarios" / "case1_constrained.yaml"
RUN_TIMEOUT = 300


def _run(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, str(ROOT / "scripts" / "run.py"), str(CASE1), "--out", str(out), "--quiet",
                           "--timeout", str(RUN_TIMEOUT), "--compose", "controller,actuation", *extra],
                          env=node_env(), cwd="/", capture_output=True, text=True, timeout=RUN_TIMEOUT + 60)


def _log(out: Path) -> str:
    return (out / "logs" / "controller+actuation.log").read_text(errors="replace")


def test_composed_lockstep_run_equals_the_offline_loop(tmp_path):
    out = tmp_path / "c1"
    r = _run(out, "--duration", "1")
    assert r.returncode == 0, r.stdout + r.stderr + _log(out)[-3000:]
    rd = load_run(out)
    off = run_scenario(scenario_from_mapping(deep_merge(load_scenario_mapping(CASE1), {"duration": 1.0})))
    assert rd.t.size == off.t.size, (rd.t.size, off.t.size)
    assert np.array_equal(rd.x, off.x) and np.array_equal(rd.p_head, off.p_head)
    assert np.array_equal(rd.command, off.command)
    log = _log(out)
    assert "controller 'arc'" in log and "run complete" in log          # both nodes in the one process
    assert not (out / "logs" / "controller.log").exists() and not (out / "logs" / "actuation.log").exists()


@pytest.mark.timing          # 3 s on the wall clock
def test_composed_realtime_run_completes_with_its_period_record(tmp_path):
    mapping = deep_merge(load_scenario_mapping(CASE1), {"duration": 3.0, "mode": "realtime"})
    g = GraphRun("composed", mapping, tmp_path / "rt", record=True, executor="events", description=False,
                 compose=("actuation", "controller"))
    assert g.compose == ("controller", "actuation")                    # the chain's order, whatever was given
    res = g.run(timeout=RUN_TIMEOUT, show_progress=False)
    assert res.ok, (res.died, _log(tmp_path / "rt")[-3000:])
    assert g.procs["controller"] is g.procs["actuation"]
    stats = load_stats(tmp_path / "rt" / "periods.npz", skip_first=100)
    # behaviour, not wall-clock luck: the run was stepped to its end and commands reached the plant (a
    # composed controller that never ran would leave every period without a command)
    assert stats.periods >= 0.9 * 2900 and stats.no_command < 0.5 * stats.periods, stats
    rd = load_run(tmp_path / "rt")
    assert rd.t[-1] > 2.9 and np.max(np.abs(rd.x[:, 0] - rd.x[0, 0])) > 1e-3    # the rod moved
    lifecycle = (tmp_path / "rt" / "logs" / "lifecycle.log").read_text(errors="replace")
    assert "error" not in lifecycle.lower(), lifecycle[-2000:]


@pytest.mark.parametrize("group, message", [
    (("controller",), "at least two nodes"),
    (("controller", "controller"), "named twice"),
    (("controller", "recorder"), "cannot be composed"),
    (("controller", "bridge"), "cannot be composed"),
])
def test_groups_that_cannot_be_composed_are_refused(group, message):
    with pytest.raises(ValueError, match=message):
        check_group(group)


def test_composition_is_refused_where_it_cannot_run(tmp_path):
    case1 = load_scenario_mapping(CASE1)
    with pytest.raises(ValueError, match="different hosts"):
        GraphRun("x", case1, tmp_path / "x", compose=("controller", "actuation"), hosts={"controller": "ns1"})
    can = load_scenario_mapping(ROOT / "config" / "scenarios" / "case1_over_can.yaml")
    with pytest.raises(ValueError, match="over CAN"):
        GraphRun("x", can, tmp_path / "y", compose=("controller", "actuation"))
    from ehm.runner import run_scenario_file

    with pytest.raises(ValueError, match="not with single_process"):
        run_scenario_file(CASE1, out=tmp_path / "z", single_process=True, compose=("controller", "actuation"))
