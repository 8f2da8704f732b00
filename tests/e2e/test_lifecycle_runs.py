"""The runner's lifecycle manager on the multi-process graph (ehm.nodes.lifecycle_manager): it configures and
activates the controller and the actuation node, reports a node stuck in (or failing) a transition by name
and transition and fails the run; in real time the valves are enabled only through it.

Oracles: a stuck node never answers, so the report comes after the transition timeout (2 s here) and the
lockstep never starts (the actuation node is activated only after the controller); case 1 moves the rod at
≈ 0.2 m/s during a stroke, so an activated real-time graph shows |ẋ| well above 0.05 m/s in the bag.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.runner import GraphRun
from ehm.sim.scenario import deep_merge, load_scenario_mapping
from ros_helpers import communicate_or_explain

pytestmark = [pytest.mark.e2e, pytest.mark.ros]
ROOT = Path(__file__).resolve().parents[2]
TRANSITION_TIMEOUT = 2.0    # [s wall] the run's wait for one transition's answer


def _case1(duration: float, **patch) -> dict:
    m = load_scenario_mapping(ROOT / "config/scenarios/case1_constrained.yaml")
    m = {k: v for k, v in m.items() if k != "variants"}
    return deep_merge(m, {"duration": duration, **patch})


@pytest.mark.parametrize("node, transition, kind, report", [
    ("controller", "configure", "hang", "/ehm/controller stuck in transition 'configure': no answer within 2 s"),
    ("actuation", "activate", "fail", "/ehm/actuation: transition 'activate' failed (state now 'inactive')"),
])
def test_a_node_stuck_in_or_failing_a_transition_is_reported_and_fails_the_run(tmp_path, capsys, node, transition,
                                                                               kind, report):
    g = GraphRun("stuck", _case1(1.0), tmp_path / "run", record=False, executor="events", description=False,
                 extra_node_options={node: {"fault_transition": transition, "fault_kind": kind}})
    g.lifecycle_transition_timeout = TRANSITION_TIMEOUT
    res = g.run(timeout=90, show_progress=False)
    err = capsys.readouterr().err
    assert not res.ok and "lifecycle" in res.died
    assert report in err, err
    assert "[run] the managed nodes are not active: stopping the run" in err
    assert not g.started(), "the lockstep started although a managed node is not active"
    assert res.wall_time < 60.0, "the report waited for more than the transition timeout"


@pytest.mark.timing          # a real-time graph on the wall clock
def test_a_real_time_run_is_activated_by_the_runner_and_deactivated_at_its_end(tmp_path):
    """Real-time case 1 (PID), 3 s: the managed nodes start with valves neutral; the manager activates
    them, the rod moves (the stroke starts at 0.5 s), and at the end it deactivates the controller."""
    g = GraphRun("rt", _case1(3.0, mode="realtime", controller={"kind": "pid"}), tmp_path / "run", record=True,
                 executor="events", description=False)
    res = g.run(timeout=120, show_progress=False)
    assert res.ok, res
    log = (tmp_path / "run" / "logs" / "lifecycle.log").read_text()
    for line in ("/ehm/controller: configure ok", "/ehm/controller: activate ok", "/ehm/actuation: activate ok",
                 "all active", "/ehm/controller: deactivate ok"):
        assert line in log, log
    assert log.index("/ehm/controller: activate ok") < log.index("/ehm/actuation: configure ok")
    rd = load_run(tmp_path / "run" / "bag")
    assert np.max(np.abs(rd.v[:, 0])) > 0.05, "the rod never moved: the valves were not enabled"


@pytest.mark.timing          # a real-time graph on the wall clock
def test_ctrl_c_deactivates_both_managed_nodes(tmp_path):
    """Real-time case 1 through scripts/run.py, interrupted (SIGINT, as Ctrl-C) once both nodes are active:
    the lifecycle manager, stopped first, deactivates the actuation node and then the controller (valves
    neutral) while they still run; the run reports the interruption (exit code 130)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import yaml

    scen = tmp_path / "rt.yaml"
    scen.write_text(yaml.safe_dump(_case1(60.0, mode="realtime", controller={"kind": "pid"})))
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run.py"), str(scen), "--out", str(out), "--quiet",
                          "--no-description", "--no-record"], cwd=str(ROOT), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    log = out / "logs" / "lifecycle.log"
    try:
        end = time.monotonic() + 60.0
        while time.monotonic() < end and not (log.exists() and "all active" in log.read_text()):
            assert p.poll() is None, p.stdout.read().decode()
            time.sleep(0.1)
        assert "all active" in log.read_text()
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        text = communicate_or_explain(p, 60, out / "logs")
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, text
    lines = log.read_text()
    assert "/ehm/actuation: deactivate ok" in lines and "/ehm/controller: deactivate ok" in lines, lines
    assert lines.index("/ehm/actuation: deactivate ok") < lines.index("/ehm/controller: deactivate ok")
    assert "stopped (inactive: deactivated: valves neutral)" in (out / "logs" / "actuation.log").read_text()
