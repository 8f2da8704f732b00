"""Fault injection on the multi-process graph: SIGKILL of each node in turn during a lockstep run. The others
keep running, the machine goes to its safe state, the run reports which node died and fails, and the bag
keeps the data."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.runner import GraphRun
from ehm.sim.scenario import deep_merge, load_scenario_mapping

pytestmark = [pytest.mark.e2e, pytest.mark.ros]
ROOT = Path(__file__).resolve().parents[2]
T_KILL, DURATION = 0.8, 2.5     # [s] sim time: case 1 moves at ~0.1 m/s at the kill


@pytest.mark.parametrize("victim", ["command", "planner", "controller", "actuation"])
def test_sigkill_each_node(tmp_path, victim):
    mapping = deep_merge(load_scenario_mapping(ROOT / "config/scenarios/case1_constrained.yaml"),
                         {"duration": DURATION})
    g = GraphRun(victim, mapping, tmp_path / "run", record=True, executor="events",
                 extra_node_options={n: {"lockstep_timeout": 0.5} for n in ("actuation", "planner", "controller")})
    killed = {}

    def hook(run, t):
        if not killed and t >= T_KILL:
            os.kill(run.procs[victim].pid, signal.SIGKILL)
            killed["t"] = t

    res = g.run(timeout=120, show_progress=False, hook=hook)
    assert killed, "the run never reached the kill time"
    assert victim in res.died and not res.ok              # reported, and the run fails
    others = [n for n in ("command", "planner", "controller", "actuation", "recorder") if n != victim]
    for n in others:                                     # nobody else died (stopped cleanly by the runner)
        assert res.exit_codes[n] in (0, None), (n, res.exit_codes)
    rd = load_run(tmp_path / "run" / "bag")
    assert rd.t[-1] >= killed["t"] - 1.0                 # the bag keeps everything up to the kill
    if victim == "actuation":
        return                                           # no more time: nothing else to check
    # the others kept running to the end (if not: the node logs, with the stacks the runner asked the
    # nodes for at its timeout, say where they waited)
    assert rd.t[-1] == pytest.approx(DURATION), "\n".join(
        f"--- {n}.log\n" + (tmp_path / "run" / "logs" / f"{n}.log").read_text(errors="replace")[-4000:]
        for n in ("actuation", "planner", "command") if (tmp_path / "run" / "logs" / f"{n}.log").exists())
    # the victim's last message in the bag is when it died (the progress line only bounds it from below)
    t_dead = {"command": rd.t_cmd[-1], "planner": rd.t_plan[-1], "controller": rd.t_ctrl[-1]}[victim]
    assert t_dead >= killed["t"] - 0.6 and t_dead < DURATION - 0.3
    if victim == "command":   # planner holds the last target: the cylinder comes to rest and stays
        assert np.max(np.abs(rd.v[rd.t > DURATION - 0.2, 0])) < 1e-3
        assert np.max(np.abs(rd.vp[rd.t_plan > DURATION - 0.2, 0])) < 1e-9
    else:
        if victim == "planner":   # controller: plan stale 50 ms after the last sample -> valves neutral
            # (a killed publisher's last samples may reach the controller but not the recorder: the last
            # plan in the bag only bounds the death from below, so allow a few planner periods)
            after = rd.t_ctrl > t_dead
            u, tc = rd.command[after, 0], rd.t_ctrl[after]
            nonzero = np.nonzero(u != 0.0)[0]
            t_neutral = tc[nonzero[-1] + 1] if nonzero.size else tc[0]
            assert nonzero.size < u.size, "the valves never went neutral"
            assert t_neutral - t_dead <= 0.05 + 0.05, (t_dead, t_neutral)
            t_dead = t_neutral - 0.05     # from here on: the valves are neutral 50 ms after the death
        # (controller killed: the actuation applies neutral from the first tick without a command)
        # the rod stops within 50 ms of sim time after the valves close and stays stopped
        assert np.max(np.abs(rd.v[rd.t > t_dead + 0.05 + 0.05, 0])) < 2e-3


def test_nodes_write_their_stacks_when_the_runner_asks(tmp_path):
    """What the runner does before it kills a node that hung, or at its timeout (GraphRun.dump_stacks):
    every node process asked, and the lifecycle manager, writes all its threads' stacks to its log
    (faulthandler on SIGUSR1) and goes on; the run completes."""
    mapping = deep_merge(load_scenario_mapping(ROOT / "config/scenarios/case1_constrained.yaml"), {"duration": 1.0})
    g = GraphRun("stacks", mapping, tmp_path / "run", record=False, executor="events", description=False)
    asked = {}

    def hook(run, t):
        if not asked and t >= 0.3:
            run.dump_stacks(["planner", "controller", "lifecycle"])
            asked["t"] = t

    res = g.run(timeout=120, show_progress=False, hook=hook)
    assert asked and res.ok, res.died
    for node in ("planner", "controller"):
        log = (tmp_path / "run" / "logs" / f"{node}.log").read_text(errors="replace")
        assert "most recent call first" in log and "ehm/nodes/process.py" in log, log[-2000:]
    log = (tmp_path / "run" / "logs" / "lifecycle.log").read_text(errors="replace")   # the manager goes on too
    assert "most recent call first" in log and "lifecycle_manager.py" in log, log[-2000:]
    assert "most recent call first" not in (tmp_path / "run" / "logs" / "actuation.log").read_text(errors="replace")
