"""Trajectory goals and the machine description on real nodes (the lockstep graph spun in-process, with the
description node): the action /ehm/command/follow_joint_trajectory — success with feedback, a path-tolerance
violation, cancel and preemption that decelerate within the planner's bounds, a goal during the e-stop —
the /ehm/joint_trajectory topic with bad and unreachable input, /joint_states and /tf against the
kinematics, /robot_description (latched) parsed, markers present; and the lockstep graph equal to the
offline loop on a trajectory scenario."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy

from ehm.command.trajectory_goal import ErrorCode, TrajectoryGoal, TrajectoryPoint
from ehm.nodes.common import TOPICS, make_executor, qos, time_to_ns
from ehm.nodes.qos import latched_qos
from ehm.sim.scenario import deep_merge, load_scenario_mapping

# the arm's lockstep graph in one process runs at 0.05–0.3× real time on this shared machine: a test here
# spins 3–7 s of sim time (≈ 130 s wall at load 12), so the hang guard is above the default 300 s
pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
JOINTS = ("boom_joint", "arm_joint", "tilt_joint")
CYLS = ("boom", "arm", "tilt")
Q0 = np.array([0.46442586, -1.9586738, -0.00575206])    # arm_goal's start (IK of its initial pose) [rad]
REST = (0.0, 0.0, 0.0)


def _mapping(duration: float, goals=None):
    m = deep_merge(load_scenario_mapping(SCEN / "arm_goal.yaml"), {"duration": duration})
    m["command"]["trajectory"]["goals"] = goals or []
    return m


class GoalGraph:
    """The lockstep graph of arm_goal (without scheduled goals) + description node + a client node."""

    def __init__(self, duration: float = 30.0):
        from rclpy.action import ActionClient
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from ehm_msgs.action import FollowJointTrajectory
        from ehm_msgs.msg import CylinderTrajectory
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, String
        from tf2_msgs.msg import TFMessage
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        from ehm.nodes.inprocess import build_graph

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.nodes = build_graph(_mapping(duration), None, context=self.ctx, description=True)
        self.client_node = rclpy.create_node("goal_client", context=self.ctx)
        cn = self.client_node
        self.client = ActionClient(cn, FollowJointTrajectory, "/ehm/command/follow_joint_trajectory")
        self.estop = cn.create_publisher(Bool, TOPICS["estop"], latched_qos())
        self.traj = cn.create_publisher(JointTrajectory, "/ehm/joint_trajectory", qos(10))
        self.rec = {"x": {}, "plan": [], "js": {}, "tf": {}, "markers": [], "urdf": [], "static": []}
        cn.create_subscription(JointState, TOPICS["cylinder_states"], lambda m: self.rec["x"].__setitem__(
            time_to_ns(m.header.stamp), np.array(m.position)), qos())
        cn.create_subscription(CylinderTrajectory, TOPICS["planned"], lambda m: self.rec["plan"].append(
            (time_to_ns(m.header.stamp), np.array(m.velocity), np.array(m.acceleration))), qos())
        cn.create_subscription(JointState, "/joint_states", lambda m: self.rec["js"].__setitem__(
            time_to_ns(m.header.stamp), m), 100)
        cn.create_subscription(TFMessage, "/tf", lambda m: self.rec["tf"].__setitem__(
            time_to_ns(m.transforms[0].header.stamp), m), 100)
        cn.create_subscription(MarkerArray, "/ehm/markers", lambda m: self.rec["markers"].append(m), 100)
        self._latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._String, self._TFMessage = String, TFMessage
        self.ex = make_executor("single", context=self.ctx)
        for n in [*self.nodes.values(), cn]:
            self.ex.add_node(n)
        self.feedback = []

    def late_latched_subscriptions(self):
        """Subscribe /robot_description and /tf_static after the fact: transient local delivers them."""
        cn = self.client_node
        cn.create_subscription(self._String, "/robot_description", lambda m: self.rec["urdf"].append(m.data),
                               self._latched)
        cn.create_subscription(self._TFMessage, "/tf_static", lambda m: self.rec["static"].append(m), self._latched)

    @property
    def t(self) -> float:
        """Sim time [s] of the command node's last command tick."""
        return self.nodes["command"]._sim_t

    def spin_until(self, pred, timeout: float = 120.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            if self.nodes["actuation"].done:
                return pred()
            self.ex.spin_once(timeout_sec=0.01)
        return pred()

    def spin_sim(self, seconds: float) -> None:
        t_end = self.t + seconds
        assert self.spin_until(lambda: self.t >= t_end), f"sim time stuck at {self.t}"

    def send(self, goal: TrajectoryGoal):
        """Send an action goal; returns (goal handle, result future)."""
        from ehm.nodes.goal_msgs import goal_to_msg

        assert self.client.wait_for_server(timeout_sec=10.0)
        fut = self.client.send_goal_async(goal_to_msg(goal), feedback_callback=lambda m: self.feedback.append(
            m.feedback))
        assert self.spin_until(fut.done, 30.0)
        handle = fut.result()
        assert handle.accepted
        return handle, handle.get_result_async()

    def result(self, fut, timeout: float = 120.0):
        assert self.spin_until(fut.done, timeout), "no result"
        return fut.result()

    def q(self) -> np.ndarray:
        kin = self.nodes["command"].layer.kinematics
        return kin.joint_angles(self.rec["x"][max(self.rec["x"])])

    def planned_within_bounds(self, since_ns: int = 0) -> bool:
        lim = self.nodes["command"].layer.source.executor.limits
        for ns, v, a in self.rec["plan"]:
            if ns < since_ns:
                continue
            if np.any(v > np.array(lim.v_max) + 1e-9) or np.any(v < np.array(lim.v_min) - 1e-9) or \
                    np.any(a > np.array(lim.a_max) + 1e-9) or np.any(a < np.array(lim.a_min) - 1e-9):
                return False
        return True

    def close(self):
        self.ex.shutdown()
        for n in [*self.nodes.values(), self.client_node]:
            n.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def graph():
    g = GoalGraph()
    try:
        assert g.spin_until(lambda: g.t >= 0.2, 120.0), "the graph did not start"
        yield g
    finally:
        g.close()


def _joint_goal(q_points, times, **kw) -> TrajectoryGoal:
    return TrajectoryGoal(JOINTS, tuple(TrajectoryPoint(t, tuple(q), REST) for t, q in zip(times, q_points)), **kw)


def test_goal_succeeds_with_feedback_and_description_matches_kinematics(graph):
    """A joint-space goal through the action ends SUCCESSFUL with its final error inside the default goal
    tolerance; feedback came at the command rate with error = desired − actual; the arm is at the goal.
    /joint_states and /tf of the same stamps agree with the kinematics of /ehm/cylinder_states; the URDF
    (latched) parses; markers of all four kinds were published."""
    from scipy.spatial.transform import Rotation
    from urdf_parser_py.urdf import URDF

    q_goal = Q0 + [0.1, 0.1, 0.1]
    handle, fut = graph.send(_joint_goal([q_goal], [2.0]))
    res = graph.result(fut).result
    assert res.error_code == ErrorCode.SUCCESSFUL, res.error_string
    tol = graph.nodes["command"].layer.source.executor.params.joint.goal_position
    assert list(res.joint_names) == list(JOINTS) and np.all(np.abs(res.final_error.positions) <= tol)
    assert len(graph.feedback) >= 30                    # 2 s at 20 Hz
    fb = graph.feedback[-1]
    np.testing.assert_allclose(np.array(fb.error.positions), np.array(fb.desired.positions) - np.array(fb.actual.positions),
                               atol=1e-12)
    graph.spin_sim(0.3)
    np.testing.assert_allclose(graph.q(), q_goal, atol=tol)

    # /joint_states and /tf against the kinematics at the same stamps
    kin = graph.nodes["command"].layer.kinematics
    common = sorted(set(graph.rec["js"]) & set(graph.rec["x"]) & set(graph.rec["tf"]))
    assert len(common) > 50
    for ns in common[::10]:
        x = graph.rec["x"][ns]
        js = graph.rec["js"][ns]
        pos = dict(zip(js.name, js.position))
        np.testing.assert_allclose([pos[j] for j in JOINTS], kin.joint_angles(x), atol=1e-12)
        np.testing.assert_allclose([pos[f"{c}_cylinder"] for c in CYLS], x, atol=0)
        # compose base_link -> boom -> arm -> tool from /tf: the tool frame's origin and pitch equal FK of
        # the tool's pivot; the tool pose T is tool_tip (a static offset along the tool)
        tfs = {t.child_frame_id: t for t in graph.rec["tf"][ns].transforms}
        T = np.eye(4)
        for link in ("boom", "arm", "tool"):
            tr = tfs[link].transform
            M = np.eye(4)
            M[:3, :3] = Rotation.from_quat([tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w]).as_matrix()
            M[:3, 3] = [tr.translation.x, tr.translation.y, tr.translation.z]
            T = T @ M
        pose = kin.forward(x)
        tip = T @ np.array([kin.geometry.link_lengths[2], 0.0, 0.0, 1.0])
        np.testing.assert_allclose([tip[0], tip[2]], [pose.x, pose.z], atol=1e-9)
        # the tool pitch is a rotation about +y (as in the PoseStamped of /ehm/end_effector/*)
        assert math.atan2(-T[2, 0], T[0, 0]) == pytest.approx(pose.pitch, abs=1e-9)

    graph.late_latched_subscriptions()
    assert graph.spin_until(lambda: graph.rec["urdf"] and graph.rec["static"], 20.0)
    robot = URDF.from_xml_string(graph.rec["urdf"][0])
    assert {j.name for j in robot.joints if j.type == "revolute"} == set(JOINTS)
    assert {t.child_frame_id for t in graph.rec["static"][0].transforms} >= {"tool_tip", "payload"}
    last = graph.rec["markers"][-1]
    assert {m.ns for m in last.markers} == {"cylinders", "payload", "tool_path", "tipping"}
    path = [m for m in last.markers if m.ns == "tool_path" and m.id == 0][0]
    assert len(path.points) > 10                          # the tool moved ~0.2 m, a point every 2 mm
    tip = [m for m in last.markers if m.ns == "tipping" and m.type == 9][0]
    assert tip.text.startswith("stable")


def test_path_tolerance_violation_aborts_and_stops(graph):
    """A goal whose path tolerance (0.1 mrad) the arm cannot keep is aborted PATH_TOLERANCE_VIOLATED with the
    joint named; the arm is stopped within the planner's bounds."""
    from ehm.command.trajectory_goal import JointTolerance

    goal = _joint_goal([Q0 + [0.1, 0.0, 0.0]], [2.0], path_tolerance=(JointTolerance("boom_joint", 1e-4),))
    t0_ns = int(graph.t * 1e9)
    _, fut = graph.send(goal)
    res = graph.result(fut).result
    assert res.error_code == ErrorCode.PATH_TOLERANCE_VIOLATED
    assert "boom_joint position error" in res.error_string
    graph.spin_sim(1.0)
    assert graph.planned_within_bounds(t0_ns)


def test_cancel_and_preemption_decelerate_within_the_planner_bounds(graph):
    """Cancel mid-way: CANCELED once at rest, the plan decelerating inside the planner's acceleration bounds;
    a newer goal preempts the active one (PREEMPTED), and itself succeeds."""
    t0_ns = int(graph.t * 1e9)
    handle, fut = graph.send(_joint_goal([Q0 + [0.2, 0.2, 0.2]], [3.0]))
    graph.spin_sim(1.2)
    cancel = handle.cancel_goal_async()
    assert graph.spin_until(cancel.done, 20.0) and len(cancel.result().goals_canceling) == 1
    res = graph.result(fut)
    assert res.result.error_code == ErrorCode.CANCELED and res.status == 5   # GoalStatus.STATUS_CANCELED
    assert graph.planned_within_bounds(t0_ns)
    q_stop = graph.q()
    assert np.all(np.abs(q_stop - Q0) > 0.02) and np.all(np.abs(q_stop - Q0) < 0.19)   # stopped on the way

    _, fut_a = graph.send(_joint_goal([Q0], [3.0]))
    graph.spin_sim(1.0)
    _, fut_b = graph.send(_joint_goal([Q0 + [0.05, 0.05, 0.05]], [2.5]))
    ra = graph.result(fut_a)
    assert ra.result.error_code == ErrorCode.PREEMPTED and ra.status == 6    # STATUS_ABORTED
    rb = graph.result(fut_b).result
    assert rb.error_code == ErrorCode.SUCCESSFUL, rb.error_string
    assert graph.planned_within_bounds(t0_ns)


def test_goal_during_estop_refused_and_topic_input_validated(graph, capfd):
    """During the e-stop a goal ends ESTOP (nothing moves); after the release one succeeds. A JointTrajectory
    on /ehm/joint_trajectory with NaN or an unreachable point is refused with an ERROR naming the reason; a
    valid one is executed."""
    from std_msgs.msg import Bool
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ehm.nodes.goal_msgs import duration_msg

    graph.estop.publish(Bool(data=True))
    graph.spin_sim(0.2)
    _, fut = graph.send(_joint_goal([Q0 + [0.05, 0.0, 0.0]], [1.0]))
    res = graph.result(fut).result
    assert res.error_code == ErrorCode.ESTOP and "e-stop" in res.error_string
    q_hold = graph.q()
    graph.spin_sim(0.5)
    np.testing.assert_allclose(graph.q(), q_hold, atol=2e-3)
    graph.estop.publish(Bool(data=False))
    graph.spin_sim(0.2)

    ex = graph.nodes["command"].layer.source.executor

    def traj(names, positions, t=2.0):
        return JointTrajectory(joint_names=list(names), points=[JointTrajectoryPoint(
            positions=list(positions), velocities=[0.0] * len(names), time_from_start=duration_msg(t))])

    graph.traj.publish(traj(JOINTS, [float("nan"), 0.0, 0.0]))
    graph.traj.publish(traj(CYLS, [0.1, 0.9, 0.1]))                 # the arm's stroke is 0.4 m
    graph.spin_sim(0.3)
    assert ex.active_goal_id is None
    graph.traj.publish(traj(JOINTS, Q0 + [0.05, 0.0, 0.0]))
    assert graph.spin_until(lambda: ex.active_goal_id is not None, 30.0)
    err = capfd.readouterr().err
    assert "rejected joint_trajectory (INVALID_GOAL)" in err and "must be finite" in err
    assert "rejected joint_trajectory (UNREACHABLE)" in err and "arm = 0.9 m is outside its stroke" in err
    assert "refused follow_joint_trajectory goal (ESTOP)" in err


def test_lockstep_graph_equals_offline_loop_on_a_trajectory_scenario(tmp_path):
    """arm_goal (its scheduled joint-space goal from t = 0.5 s), 1.5 s: the recorded states of the graph equal
    the offline loop's bit for bit, and so do the setpoints."""
    from ehm.analysis.bagdata import load_run
    from ehm.nodes.inprocess import run_inprocess
    from ehm.sim.loop import run_scenario
    from ehm.sim.scenario import scenario_from_mapping

    mapping = deep_merge(load_scenario_mapping(SCEN / "arm_goal.yaml"), {"duration": 1.5})
    assert run_inprocess(mapping, tmp_path / "bag", timeout=300)
    rd = load_run(tmp_path / "bag")
    off = run_scenario(scenario_from_mapping(mapping))
    assert np.array_equal(rd.x, off.x) and np.array_equal(rd.p_head, off.p_head)
    assert np.array_equal(rd.xd, off.xd) and np.array_equal(rd.xp, off.xp)
    assert np.ptp(off.xd[:, 0]) > 0.005                 # the goal moved the boom's setpoint by > 5 mm
