"""Namespaces end to end (issue 16, item 1): ``scripts/run.py --namespace NAME`` runs the whole graph as
separate processes under /NAME. Two such graphs (/m1, /m2) at the same time on one ROS domain record, each,
the bag of the graph alone in the default namespace /ehm (lockstep: every payload and stamp equal, topic
names differ only by the namespace); the analysis reads such a bag as it is and the replay tool puts it
onto the namespace it is given."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.runner import node_env

# timing: three whole lockstep runs through the runner, two of them at once (12 processes on the machine),
# and a replay on the wall clock
pytestmark = [pytest.mark.e2e, pytest.mark.ros, pytest.mark.timing]
ROOT = Path(__file__).resolve().parents[2]
PY = str(ROOT / ".venv" / "bin" / "python")
CASE1 = ROOT / "config" / "scenarios" / "case1_constrained.yaml"
RUN_TIMEOUT = 300


def _run(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([PY, str(ROOT / "scripts" / "run.py"), str(CASE1), "--duration", "1", "--out", str(out),
                             "--quiet", "--timeout", str(RUN_TIMEOUT), *extra], env=node_env(), cwd="/",
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _raw(bag: Path):
    from rosbags.highlevel import AnyReader

    from ehm.bag import typestore

    with AnyReader([bag], default_typestore=typestore()) as r:
        return sorted((c.topic, t, bytes(raw)) for c, t, raw in r.messages())


def _renamed(raw, ns: str):
    """The topics of a bag of namespace /ns named as in the default namespace."""
    return sorted((t.replace(f"/{ns}/", "/ehm/", 1) if t != f"/{ns}/clock" else "/clock", s, p) for t, s, p in raw)


def test_two_graphs_in_namespaces_on_one_domain_record_the_bag_of_one_alone(tmp_path):
    alone = _run(tmp_path / "alone")
    out, _ = alone.communicate(timeout=RUN_TIMEOUT + 30)
    assert alone.returncode == 0, out
    runs = {ns: _run(tmp_path / ns, "--namespace", ns) for ns in ("m1", "m2")}
    for ns, p in runs.items():
        out, _ = p.communicate(timeout=RUN_TIMEOUT + 30)
        assert p.returncode == 0, (ns, out, (tmp_path / ns / "logs" / "actuation.log").read_text()[-3000:])
    ref = _raw(tmp_path / "alone" / "bag")
    assert len(ref) > 1000
    for ns in runs:
        raw = _raw(tmp_path / ns / "bag")
        assert all(t.startswith(f"/{ns}/") for t, _, _ in raw), "a topic outside the graph's namespace"
        assert _renamed(raw, ns) == ref, f"the bag of /{ns} differs from the graph's alone"
    # the analysis reads the namespaced bag as it is
    a, b = load_run(tmp_path / "alone"), load_run(tmp_path / "m1")
    assert np.array_equal(a.x, b.x) and np.array_equal(a.command, b.command) and np.array_equal(a.xp, b.xp)

    # replay.py puts the /m1 bag's setpoints onto namespace /m3 (and nothing onto /ehm or /m1)
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("ns_replay_listener")
    got = {t: [] for t in ("/m3/setpoints", "/ehm/setpoints", "/m1/setpoints")}
    for t, msgs in got.items():
        node.create_subscription(JointState, t, msgs.append, 100)
    p = subprocess.Popen([PY, str(ROOT / "scripts" / "replay.py"), str(tmp_path / "m1"), "--topics", "/ehm/setpoints",
                          "--rate", "4", "--wait-for-subscribers", "1", "--namespace", "m3"], env=node_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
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
    assert [m.position[0] for m in got["/m3/setpoints"]] == list(b.xd[:, 0])
    assert not got["/ehm/setpoints"] and not got["/m1/setpoints"]


def test_run_refuses_a_bad_namespace(tmp_path):
    r = subprocess.run([PY, str(ROOT / "scripts" / "run.py"), str(CASE1), "--namespace", "9lives", "--out",
                        str(tmp_path / "x"), "--quiet"], capture_output=True, text=True, timeout=120, env=node_env())
    assert r.returncode == 2 and "not a ROS namespace" in r.stderr, r.stdout + r.stderr


def test_a_node_started_by_hand_renamed_and_namespaced_takes_the_runs_params_file(tmp_path):
    """``python -m ehm.nodes.planner --ros-args -r __ns:=/site/m9 -r __node:=planner_a --params-file
    <out>/params/planner.yaml``: the file (keyed /**) applies, and the node's topics are its namespace's."""
    import rclpy

    from ehm.runner import GraphRun, python_executable
    from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

    mapping = next(iter(expand_variants(deep_merge(load_scenario_mapping(CASE1), {"duration": 1.0})).values()))
    files = GraphRun("by_hand", mapping, tmp_path, description=False)._write_params()
    p = subprocess.Popen([python_executable(), "-m", "ehm.nodes.planner", "--ros-args", "-r", "__ns:=/site/m9",
                          "-r", "__node:=planner_a", "--params-file", str(files["planner"])], env=node_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    probe = rclpy.create_node("ns_probe")
    try:
        deadline, subs = time.monotonic() + 60, []
        while time.monotonic() < deadline and p.poll() is None:
            rclpy.spin_once(probe, timeout_sec=0.1)
            subs = [(i.node_name, i.node_namespace) for i in probe.get_subscriptions_info_by_topic("/site/m9/setpoints")]
            # endpoints are discovered one after the other, their node's name a moment later
            if subs and "_NODE_NAME_UNKNOWN_" not in subs[0] and probe.count_publishers("/site/m9/planned"):
                break
        assert subs == [("planner_a", "/site/m9")], (subs, p.poll())
        assert probe.count_publishers("/site/m9/planned") == 1 and probe.count_publishers("/ehm/planned") == 0
    finally:
        p.terminate()
        out, _ = p.communicate(timeout=30)
        probe.destroy_node()
        rclpy.shutdown()
    assert "configuration error" not in out, out
