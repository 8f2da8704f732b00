"""The user-facing scripts end to end: run.py starts the nodes as separate processes and records; the
recorded run equals the offline loop; analyze.py writes metrics and figures; replay.py republishes a bag;
a SIGKILLed recorder neither stops nor disturbs the control loop and bag_recover.py salvages its bag."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.runner import GraphRun, node_env
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, load_scenario_mapping, scenario_from_mapping

pytestmark = [pytest.mark.e2e, pytest.mark.ros]
ROOT = Path(__file__).resolve().parents[2]
PY = str(ROOT / ".venv" / "bin" / "python")


def _script(*args, timeout=180, **kw):
    env = node_env()
    return subprocess.run([PY, *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=kw.get("cwd", "/"))


@pytest.mark.timing          # the replay runs at 4x on the wall clock while a subscriber counts
def test_run_analyze_replay(tmp_path):
    out = tmp_path / "c1"
    r = _script(ROOT / "scripts" / "run.py", ROOT / "config/scenarios/case1_constrained.yaml", "--duration", "1.5",
                "--out", out, "--quiet")
    assert r.returncode == 0, r.stdout + r.stderr
    rd = load_run(out)
    m = deep_merge(load_scenario_mapping(ROOT / "config/scenarios/case1_constrained.yaml"), {"duration": 1.5})
    off = run_scenario(scenario_from_mapping(m))
    assert rd.t.size == off.t.size, (rd.t.size, off.t.size)
    assert np.array_equal(rd.x, off.x) and np.array_equal(rd.p_head, off.p_head)

    a = _script(ROOT / "scripts" / "analyze.py", out, "--out", tmp_path / "ana")
    assert a.returncode == 0, a.stdout + a.stderr
    res = json.loads((tmp_path / "ana" / "metrics.json").read_text())
    assert res["case"] == "constrained" and res["runs"]["c1"]["bound_violations"] == 0
    assert (tmp_path / "ana" / "fig5_3_constrained_c1.png").stat().st_size > 10_000

    # replay the setpoints at 4x while a subscriber counts them; the replay starts once the listener has
    # matched (the 30 setpoints take 0.375 s at 4x: in a fresh-clone CI run the fixed 0.5 s start delay
    # ended before discovery on a loaded machine and the listener got 0 of 30)
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("replay_listener")
    got = []
    node.create_subscription(JointState, "/ehm/setpoints", got.append, 100)
    p = subprocess.Popen([PY, str(ROOT / "scripts" / "replay.py"), str(out), "--topics", "/ehm/setpoints",
                          "--rate", "4", "--wait-for-subscribers", "1"], env=node_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while p.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        if p.poll() is None:
            p.kill()
        node.destroy_node()
        rclpy.shutdown()
    assert p.returncode == 0, p.stdout.read()
    assert len(got) == rd.t_cmd.size, (len(got), rd.t_cmd.size)
    assert [m.position[0] for m in got] == list(rd.xd[:, 0])


def test_bad_scenario_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    text = (ROOT / "config/scenarios/case1_constrained.yaml").read_text().replace("v_max: [0.20]", "v_max: [-0.20]")
    bad.write_text(text)
    r = _script(ROOT / "scripts" / "run.py", bad, "--out", tmp_path / "x", "--quiet")
    assert r.returncode == 2
    assert "v_max" in r.stderr


def test_killed_recorder_does_not_stop_control_and_bag_is_recoverable(tmp_path):
    mapping = deep_merge(load_scenario_mapping(ROOT / "config/scenarios/case1_constrained.yaml"), {"duration": 4.0})
    g = GraphRun("kill", mapping, tmp_path / "run", record=True, executor="events")
    g.start()
    killed_at = None
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            t = g.progress()
            if killed_at is None and t >= 1.5:
                os.kill(g.procs["recorder"].pid, signal.SIGKILL)
                killed_at = t
            if g.procs["actuation"].poll() is not None:
                break
            time.sleep(0.02)
        assert g.procs["actuation"].returncode == 0, "control loop did not complete"
        assert g.progress() == pytest.approx(4.0)
    finally:
        g.stop()
    assert killed_at is not None
    r = _script(ROOT / "scripts" / "bag_recover.py", tmp_path / "run", tmp_path / "recovered")
    assert r.returncode == 0, r.stdout + r.stderr
    rd = load_run(tmp_path / "recovered")
    # everything up to 1 s before the kill is there (killed_at is a lower bound of the sim time at the kill)
    assert rd.t[-1] >= killed_at - 1.0
    assert np.all(np.diff(rd.t) > 0)


def _node_pids(out: Path) -> list[int]:
    """pids of live processes whose command line names a parameter file under ``out``."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_bytes().split(b")")[-1].split()[0]
        except OSError:
            continue
        if str(out) in cmd and "ehm.nodes." in cmd and state != b"Z":
            pids.append(int(d.name))
    return pids


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["sigterm", "sigkill"])
def test_a_killed_runner_leaves_no_nodes_behind(tmp_path, sig):
    """SIGTERM stops the nodes like Ctrl-C; after a SIGKILL (nothing to clean up) the nodes notice that
    their runner is gone and exit by themselves, so no orphan keeps talking on the domain."""
    out = tmp_path / "run"
    p = subprocess.Popen([PY, str(ROOT / "scripts" / "run.py"), str(ROOT / "config/scenarios/case1_constrained.yaml"),
                          "--duration", "120", "--out", str(out), "--quiet"], env=node_env(),
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = out / "logs" / "actuation.log"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (log.exists() and b"graph ready" in log.read_bytes()):
            time.sleep(0.1)
        assert log.exists() and b"graph ready" in log.read_bytes(), "the run did not start"
        from ehm.runner import NODES, TOOL_NODES

        assert len(_node_pids(out)) == len(NODES) + len(TOOL_NODES)   # the graph, the recorder, the description
        p.send_signal(sig)
        p.wait(timeout=30)
        deadline = time.monotonic() + 15
        while _node_pids(out) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _node_pids(out) == []
    finally:
        if p.poll() is None:
            p.kill()
        for pid in _node_pids(out):
            os.kill(pid, signal.SIGKILL)
    if sig == signal.SIGTERM:
        assert p.returncode != 0          # interrupted, not a completed run
