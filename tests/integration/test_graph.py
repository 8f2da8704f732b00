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


def test_arm_graph_equals_offline_loop(tmp_path):
    mapping = _run("arm_square", "C1", 1.6)     # the first leg of the square starts at t = 1 s
    assert run_inprocess(mapping, tmp_path / "bag", timeout=180)
    rd = load_run(tmp_path / "bag")
    off = run_scenario(scenario_from_mapping(mapping))
    assert np.array_equal(rd.x, off.x) and np.array_equal(rd.p_head, off.p_head)
    assert np.array_equal(rd.pose_measured[:, :2], off.pose_measured[:, :2])
    assert rd.tipping_moment.size == rd.t.size and np.all(rd.tipping_moment < 0)   # stands
    # the command node takes the poses' states from the batches: one measured pose per state, same stamps
    stamps = {"/ehm/cylinder_states": [], "/ehm/end_effector/measured": []}
    for topic, _, _, msg in read_messages(tmp_path / "bag", topics=stamps):
        stamps[topic].append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    assert len(stamps["/ehm/cylinder_states"]) == rd.t.size
    assert stamps["/ehm/end_effector/measured"] == stamps["/ehm/cylinder_states"]


@pytest.mark.timing          # a real-time graph on the wall clock
def test_teleop_in_real_time_moves_the_tool_forward():
    """Realtime mode: the graph on wall-clock timers; a TwistStamped +x on /ehm/cmd_vel moves the tool
    forward; after the commands stop (teleop timeout) the tool comes to rest at the held desired pose."""
    import time

    import rclpy
    from geometry_msgs.msg import PoseStamped, TwistStamped

    from ehm.nodes.common import TOPICS, header, make_executor, qos
    from ehm.nodes.inprocess import build_graph, graph_executor

    mapping = deep_merge(load_scenario_mapping(SCEN / "teleop.yaml"), {"duration": 600.0})
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        nodes = build_graph(mapping, None, context=ctx)
        drv = rclpy.create_node("teleop_driver", context=ctx)
        pub = drv.create_publisher(TwistStamped, TOPICS["cmd_vel"], qos(10))
        poses, desired = [], []
        drv.create_subscription(PoseStamped, TOPICS["ee_measured"],   # (stamp [s], x, z); 100 Hz in real time
                                lambda m: poses.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                                                        m.pose.position.x, m.pose.position.z)), qos())
        drv.create_subscription(PoseStamped, TOPICS["ee_desired"],
                                lambda m: desired.append((m.pose.position.x, m.pose.position.z)), qos())
        ex = make_executor(graph_executor(nodes), context=ctx)   # real time in one process: events
        for n in [*nodes.values(), drv]:
            ex.add_node(n)

        def spin_for(seconds, twist=None, until=None):
            end = time.monotonic() + seconds
            last = 0.0
            while time.monotonic() < end and not (until and until()):
                if twist is not None and time.monotonic() - last > 0.05:
                    m = TwistStamped(header=header(0))
                    m.twist.linear.x = twist
                    pub.publish(m)
                    last = time.monotonic()
                ex.spin_once(timeout_sec=0.01)   # the real-time actuation node's period timer steps its periods

        spin_for(10.0, until=lambda: len(poses) > 0)   # the real-time start waits for the graph's readers
        assert poses, "no measured pose published"
        _, x0, z0 = poses[-1]
        spin_for(2.0, twist=0.1)                         # 0.1 m/s forward for 2 s of wall time
        t_stop = poses[-1][0]

        def last_window():                               # the poses of the last 0.3 s of plant time
            p = np.array(poses)
            return p[p[:, 0] >= p[-1, 0] - 0.3][:, 1:]

        def at_rest():                                   # 1 s after the stop, the last 0.3 s within 0.5 mm
            if poses[-1][0] < t_stop + 1.0:
                return False
            xs = last_window()
            return bool(len(xs) >= 10 and np.ptp(xs[:, 0]) < 5e-4 and np.ptp(xs[:, 1]) < 5e-4)

        spin_for(20.0, until=at_rest)
        rest = at_rest()
        _, x1, z1 = poses[-1]
        xd, zd = desired[-1]
        ex.shutdown()
        for n in [*nodes.values(), drv]:
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    span = np.ptp(last_window(), axis=0)
    assert rest, f"the tool did not come to rest after the teleop timeout (last 0.3 s span {span} m)"
    # moved clearly forward (at most 0.2 m were commanded; the plant may run behind the wall clock)
    assert 0.02 < x1 - x0 < 0.25, (x0, x1)
    assert abs(z1 - z0) < 0.01, (z0, z1)
    assert abs(x1 - xd) < 3e-3 and abs(z1 - zd) < 3e-3, ((x1, z1), (xd, zd))


@pytest.mark.parametrize("name, variant", [("case1_constrained", None), ("arm_square", "C1"),
                                           ("arm_square", "C3")])
def test_start_conditions_are_exactly_the_graphs_subscriptions(tmp_path, name, variant):
    """The actuation node starts the lockstep when the subscriber counts of its wait_for list are reached:
    each count must be what the graph's nodes really subscribe (fewer would start the run before a node
    listens; more would never start it), for the rig (ARC reads /ehm/hydraulics) and the arm (the
    lightweight law reads it for its pressure feedback, the open-loop law does not; the command node reads
    the state batches)."""
    import time

    import rclpy

    from ehm.nodes.inprocess import build_graph, graph_executor

    mapping = _run(name, variant, 0.5)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        nodes = build_graph(mapping, tmp_path / "bag", context=ctx)
        want = {w.rpartition(":")[0]: int(w.rpartition(":")[2]) for w in nodes["actuation"].setup.options.wait_for}
        act = nodes["actuation"]
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(act.count_subscribers(t) < c for t, c in want.items()):
            time.sleep(0.05)
        time.sleep(0.3)     # late discoveries would show up as extra subscribers
        assert {t: act.count_subscribers(t) for t in want} == want
        if name == "arm_square":
            assert want["/ehm/hydraulics"] == (2 if variant == "C1" else 1)
            assert want["/ehm/cylinder_states/batch"] == 1
        else:
            assert want["/ehm/hydraulics"] == 2 and want["/ehm/cylinder_states/batch"] == 0
        for n in nodes.values():
            if hasattr(n, "close"):
                n.close()
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
