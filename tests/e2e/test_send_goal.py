"""scripts/send_goal.py against a graph started by scripts/run.py in REAL TIME (separate processes, wall-clock
timers, the description node beside it): a joint-space goal succeeds, an unreachable one is refused with its
reason and exit code 1, a bad goal file gives exit code 2; meanwhile /joint_states (description node) agree
with the kinematics of /ehm/cylinder_states of the same stamps and come at their configured rate.

Real-time margin: the goal moves the joints by 0.1 rad in 2 s (boom cylinder ≈ 25 mm/s, a third of the
planner's 0.08 m/s bound). SUCCESSFUL means the arm was inside the default goal tolerance (0.005 rad) within
goal_time_tolerance = 5 s after the last point. In lockstep the same kind of goal is there 0.05 s after its
last point (test_goal_nodes.py), so 5 s is a 100× margin — for this shared machine: at load 12 on 2 cores
the real-time planner's plan went stale for 0.4–1.8 s at a time (valves neutral), which broke the default
0.03 rad path tolerance within 0.8 s; the goal therefore has no path limit (the path tolerance is tested in
lockstep)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from ehm.sim.scenario import deep_merge, load_scenario_mapping

pytestmark = [pytest.mark.ros, pytest.mark.timing]
ROOT = Path(__file__).resolve().parents[2]
GOAL_TIME_TOLERANCE = 5.0   # [s]
Q0 = [0.46442586, -1.9586738, -0.00575206]    # arm_goal's start [rad]


def _script(name):
    return [sys.executable, str(ROOT / "scripts" / name)]


def test_send_goal_help():
    out = subprocess.run(_script("send_goal.py") + ["--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "follow_joint_trajectory" in out.stdout and "Exit code" in out.stdout


def test_send_goal_bad_input_exits_2(tmp_path):
    bad = tmp_path / "goal.yaml"
    bad.write_text(yaml.safe_dump({"joint_names": ["boom_joint"], "points": [{"time": 1.0, "positions": [0.1]}]}))
    out = subprocess.run(_script("send_goal.py") + [str(bad)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "goal.points[0].time" in out.stderr
    out = subprocess.run(_script("send_goal.py") + ["--names", "boom", "--point", "1.0"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "expected a time and 1 positions" in out.stderr


def test_send_goal_to_a_real_time_graph(tmp_path):
    import rclpy
    from sensor_msgs.msg import JointState

    from ehm.kinematics import ArmGeometry, ArmKinematics
    from ehm.config import load

    domain = int(os.environ["ROS_DOMAIN_ID"])
    m = deep_merge(load_scenario_mapping(ROOT / "config" / "scenarios" / "arm_goal.yaml"),
                   {"mode": "realtime", "duration": 600.0})
    m["command"]["trajectory"]["goals"] = []
    scen = tmp_path / "rt_goal.yaml"
    scen.write_text(yaml.safe_dump(m))
    run = subprocess.Popen(_script("run.py") + [str(scen), "--out", str(tmp_path / "run"), "--no-record", "--quiet",
                                                "--domain-id", str(domain)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("rt_goal_probe", context=ctx)
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    states, joints = {}, {}
    node.create_subscription(JointState, "/ehm/cylinder_states", lambda msg: states.__setitem__(
        msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, np.array(msg.position)), 10000)
    node.create_subscription(JointState, "/joint_states", lambda msg: joints.__setitem__(
        msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, dict(zip(msg.name, msg.position))), 1000)

    def call(args, timeout=120.0):
        """Run send_goal.py while spinning the probe; (exit code, output)."""
        p = subprocess.Popen(_script("send_goal.py") + args + ["--domain-id", str(domain)], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
        end = time.monotonic() + timeout
        while p.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        if p.poll() is None:
            p.kill()
        return p.wait(), p.stdout.read()

    try:
        end = time.monotonic() + 120.0    # the graph is up: states flow (a goal before that is refused)
        while len(states) < 500 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        assert len(states) >= 500, "no cylinder states from the real-time graph"
        goal = tmp_path / "goal.yaml"
        names = ["boom_joint", "arm_joint", "tilt_joint"]
        goal.write_text(yaml.safe_dump({
            "joint_names": names,
            "points": [{"time_from_start": 2.0, "positions": (np.array(Q0) + 0.1).tolist(), "velocities": [0.0] * 3}],
            "path_tolerance": [{"name": n, "position": -1.0} for n in names],   # no path limit (see the docstring)
            "goal_time_tolerance": GOAL_TIME_TOLERANCE}))
        t0 = time.monotonic()
        code, out = call([str(goal), "--server-timeout", "90"], timeout=180.0)
        wall = time.monotonic() - t0
        assert code == 0, out
        assert "[result] SUCCESSFUL (0)" in out and "[feedback]" in out
        code, out = call(["--names", "boom", "arm", "tilt", "--point", "2.0", "0.1", "0.9", "0.1"])
        assert code == 1 and "[result] UNREACHABLE (-9)" in out and "arm = 0.9 m is outside its stroke" in out, out
    finally:
        os.killpg(run.pid, signal.SIGINT)
        try:
            run.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    kin = ArmKinematics(load(ArmGeometry, ROOT / "config" / "machine" / "wheel_loader_arm.yaml", section="geometry"))
    common = sorted(set(states) & set(joints))
    assert len(common) >= 50, (len(states), len(joints))
    for ns in common[:: max(1, len(common) // 50)]:
        np.testing.assert_allclose([joints[ns][j] for j in ("boom_joint", "arm_joint", "tilt_joint")],
                                   kin.joint_angles(states[ns]), atol=1e-12)
    # the configured 50 Hz on the graph's clock (stamps from the real-time actuation node): at most one state
    # per 20 ms grid interval, always; the median spacing 20 ms on an idle machine, here up to 29 ms at load
    # 12 (the real-time planner-tick states themselves came late), so the bound is 50 ms (still >= 20 Hz)
    stamps = np.array(sorted(joints))
    assert np.all(np.diff(stamps // 20_000_000) >= 1)
    assert float(np.median(np.diff(stamps))) / 1e6 <= 50.0, np.median(np.diff(stamps))
    print(f"goal round trip {wall:.1f} s wall for a 2 s trajectory")
