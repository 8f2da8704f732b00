"""The system-wide bad-input table (issue 8, item 3): one test per row.

Every input of the graph (/ehm/cmd_vel, /ehm/setpoints, /ehm/planned, /ehm/cylinder_states,
/ehm/hydraulics, /ehm/valve_commands) and the scenario file is fed values it must not trust: NaN/inf,
wrong array lengths, unknown/missing/duplicate cylinder names, setpoints beyond the stroke, unreachable
tool poses, absurd twist magnitudes, time stamps going backwards, invalid YAML values. The oracle of every
row is the documented behaviour: a clear error (a ``/rosout`` log of the node, or a ConfigError naming
the key before anything starts), no exception escaping a callback (the lockstep keeps going: the
outputs of the following ticks arrive), and nothing moving unexpectedly (neutral valves, a plan at rest,
a plant state equal to a reference plant stepped with the documented fallback command).

Each test builds its own nodes in its own rclpy Context (tests/ros_helpers.ros_context) on the lockstep
time stamps t_k = k·1 ms, plays the rest of the graph with a driver node, and destroys everything.
Every row states the expected behaviour; the four bugs these rows first revealed are fixed.
"""

from __future__ import annotations

import contextlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from ehm_msgs.msg import CylinderTrajectory, HydraulicState, ValveCommand
from geometry_msgs.msg import PoseStamped, TwistStamped
from rcl_interfaces.msg import Log
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ehm.command import Setpoint
from ehm.config import ConfigError
from ehm.nodes.common import (TOPICS, header, joint_state_msg, measurement_msgs, parameter_overrides,
                              planned_msg, qos, valve_msg)
from ehm.sim import build
from ehm.sim.layers import CommandLayer, ControlLayer, PlanningLayer, tick_time
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping
from ros_helpers import ros_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.timing]   # rigs with wall-clock lockstep timeouts of 50-200 ms
REPO = Path(__file__).resolve().parents[2]
SCEN = REPO / "config" / "scenarios"
PERIOD_NS = 1_000_000          # control period of every scenario used here (1 kHz) [ns]
PLANNER_EVERY = 10             # control ticks per planner tick (100 Hz)
COMMAND_EVERY = 50             # control ticks per command tick (20 Hz)
WAIT = 10.0                    # [s wall] generous bound for a message that must arrive
LOCKSTEP_TIMEOUT = 0.05        # [s wall] node.lockstep_timeout used to keep the fallback rows fast
DRIVER_NAME = "bad_input_driver"   # node name of the rig's driver
ERROR = int.from_bytes(Log.ERROR, "little") if isinstance(Log.ERROR, bytes) else int(Log.ERROR)
WARN = int.from_bytes(Log.WARN, "little") if isinstance(Log.WARN, bytes) else int(Log.WARN)


# --- scenarios -------------------------------------------------------------------------------------------
def _first_run(name: str) -> dict:
    return next(iter(expand_variants(load_scenario_mapping(SCEN / f"{name}.yaml")).values()))


def cylinder_mapping(duration: float = 0.5, **patch) -> dict:
    """Case 1 (single cylinder, ARC, profile command) with a short duration."""
    return deep_merge(_first_run("case1_constrained"), {"duration": duration, **patch})


def teleop_lockstep_mapping(duration: float = 5.0, **patch) -> dict:
    """The teleop scenario (working arm, twist from /ehm/cmd_vel) on the sim-time lockstep."""
    return deep_merge(_first_run("teleop"), {"duration": duration, "mode": "sim", **patch})


# --- driver ----------------------------------------------------------------------------------------------
class Driver:
    """Test node: publishes inputs, collects outputs and the nodes' /rosout log records."""

    def __init__(self, ctx):
        self.node = rclpy.create_node(DRIVER_NAME, context=ctx)
        self.got: dict[str, list] = {}
        self.logs: list[Log] = []
        rosout_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(Log, "/rosout", self.logs.append, rosout_qos)

    def pub(self, topic, msgtype):
        return self.node.create_publisher(msgtype, topic, qos())

    def sub(self, topic, msgtype) -> list:
        self.got[topic] = []
        self.node.create_subscription(msgtype, topic, self.got[topic].append, qos())
        return self.got[topic]

    def logged(self, node_name: str, level: int, *words: str) -> bool:
        """True if ``node_name`` logged a record of at least ``level`` containing all ``words``."""
        return any(r.name.endswith(node_name) and _level(r) >= level and all(w in r.msg for w in words)
                   for r in self.logs)


def _level(rec) -> int:
    lv = rec.level
    return int.from_bytes(lv, "little") if isinstance(lv, bytes) else int(lv)


@contextlib.contextmanager
def rig(node_cls, mapping: dict, node_options: dict | None = None):
    """(node under test, driver, executor) in a fresh Context; everything destroyed on exit."""
    with ros_context() as ctx:
        # the driver plays the rest of the graph: authorised on the node's inputs
        cfg = {"scenario": mapping, "node": {"authorised_publishers": [DRIVER_NAME], **(node_options or {})}}
        node = node_cls(context=ctx, parameter_overrides=parameter_overrides(cfg))
        drv = Driver(ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(drv.node)
        try:
            yield node, drv, ex
        finally:
            ex.shutdown()
            drv.node.destroy_node()
            node.destroy_node()


def wait_connected(ex, drv: Driver, node, inputs=(), outputs=()) -> None:
    assert spin_until(ex, lambda: all(node.count_subscribers(t) >= 1 for t in inputs) and
                      all(drv.node.count_subscribers(t) >= 1 for t in outputs) and
                      node.count_publishers("/rosout") >= 1, WAIT), "graph did not connect"


def spin_until_logged(ex, drv, node_name, level, *words) -> bool:
    return spin_until(ex, lambda: drv.logged(node_name, level, *words), WAIT)


def state_msgs(ns: int, names, plant):
    head, rod = build.cylinder_areas(plant)
    return measurement_msgs(ns, names, plant.measure(), head, rod)


def stroke(plant) -> np.ndarray:
    return np.array([c.stroke for c in build.plant_cylinders(plant)])


# =========================================================================================================
# /ehm/cmd_vel -> command node (teleop on the lockstep)
# =========================================================================================================
class TeleopRig:
    """Command node in teleop mode fed with the arm's state at command ticks."""

    def __init__(self, node, drv, ex, mapping):
        self.node, self.drv, self.ex = node, drv, ex
        sc = scenario_from_mapping(mapping)
        self.plant = build.build_plant(sc.plant)
        self.names = sc.names
        self.p_state = drv.pub(node.state_topic, JointState)
        self.p_twist = drv.pub(TOPICS["cmd_vel"], TwistStamped)
        self.setpoints = drv.sub(TOPICS["setpoints"], JointState)
        self.desired = drv.sub(TOPICS["ee_desired"], PoseStamped)
        wait_connected(ex, drv, node, inputs=(node.state_topic, TOPICS["cmd_vel"]),
                       outputs=(TOPICS["setpoints"], TOPICS["ee_desired"]))

    def command_tick(self, i: int) -> None:
        """Publish the (constant) state stamped at command tick i and wait for its setpoint."""
        js, _ = state_msgs(i * COMMAND_EVERY * PERIOD_NS, self.names, self.plant)
        self.p_state.publish(js)
        assert spin_until(self.ex, lambda: len(self.setpoints) >= i + 1 and len(self.desired) >= i + 1, WAIT), \
            f"no setpoint for command tick {i}"

    def twist(self, vx: float, vz: float, wy: float) -> None:
        m = TwistStamped(header=header(0))
        m.twist.linear.x, m.twist.linear.z, m.twist.angular.y = vx, vz, wy
        self.p_twist.publish(m)

    def wait_twist(self, expected) -> None:
        assert spin_until(self.ex, lambda: np.array_equal(self.node.layer.source.twist, expected), WAIT), \
            f"twist in force {self.node.layer.source.twist} != {expected}"

    def pose(self, i: int) -> np.ndarray:
        p = self.desired[i].pose
        return np.array([p.position.x, p.position.z, 2.0 * math.atan2(p.orientation.y, p.orientation.w)])


def test_cmd_vel_nan_inf_rejected():
    """NaN/±inf twists are rejected with an error log; the pose follows only the valid twist after them."""
    from ehm.nodes.command import CommandNode

    mapping = teleop_lockstep_mapping()
    with rig(CommandNode, mapping) as (node, drv, ex):
        r = TeleopRig(node, drv, ex, mapping)
        r.command_tick(0)
        for bad in ((math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)):
            r.twist(*bad)
        good = np.array([0.02, 0.0, 0.0])
        r.twist(*good)                   # same publisher, reliable: arrives after the bad ones
        r.wait_twist(good)
        r.command_tick(1)
        assert spin_until_logged(ex, drv, "command", ERROR, "rejected cmd_vel", "non-finite")
        step = r.pose(1) - r.pose(0)
        dt = COMMAND_EVERY * PERIOD_NS / 1e9
        np.testing.assert_allclose(step, good * dt, atol=1e-9)
        assert all(np.all(np.isfinite(m.position)) and np.all(np.isfinite(m.velocity)) for m in r.setpoints)


def test_cmd_vel_absurd_magnitude_clipped_to_speed_limits():
    """A 1e6 m/s (rad/s) twist moves the desired pose by exactly the speed limit × command period."""
    from ehm.nodes.command import CommandNode

    mapping = teleop_lockstep_mapping(command={"teleop": {"workspace": None}})
    tp = mapping["command"]["teleop"]
    limits = np.array([tp["max_speed_x"], tp["max_speed_z"], tp["max_pitch_rate"]])
    with rig(CommandNode, mapping) as (node, drv, ex):
        r = TeleopRig(node, drv, ex, mapping)
        r.command_tick(0)
        r.twist(1e6, -1e6, 1e6)
        r.wait_twist(limits * np.array([1.0, -1.0, 1.0]))
        r.command_tick(1)
        dt = COMMAND_EVERY * PERIOD_NS / 1e9
        np.testing.assert_allclose(r.pose(1) - r.pose(0), limits * np.array([1.0, -1.0, 1.0]) * dt, atol=1e-9)
        assert np.all(np.isfinite(r.setpoints[1].velocity))


def test_cmd_vel_beyond_workspace_clipped_and_flagged():
    """Pushing the tool up past the workspace box: the desired pose stops at z_max, a warning is logged."""
    from ehm.nodes.command import CommandNode

    z0 = teleop_lockstep_mapping()["plant"]["initial_pose"][1]
    z_max = z0 + 0.01                                     # reached within two command periods at 0.15 m/s
    mapping = teleop_lockstep_mapping(command={"teleop": {"workspace": {"z_max": z_max}}})
    with rig(CommandNode, mapping) as (node, drv, ex):
        r = TeleopRig(node, drv, ex, mapping)
        r.command_tick(0)
        r.twist(0.0, 0.15, 0.0)
        r.wait_twist(np.array([0.0, 0.15, 0.0]))
        for i in range(1, 6):
            r.command_tick(i)
        z = np.array([r.pose(i)[1] for i in range(6)])
        assert np.all(z <= z_max + 1e-9) and z[-1] == pytest.approx(z_max, abs=1e-6)
        assert spin_until_logged(ex, drv, "command", WARN, "setpoint limited", "workspace limit")


def test_cmd_vel_stamps_backwards_do_not_matter():
    """Twist header stamps are not trusted: a twist stamped 1000 s ahead and a later one stamped at 0 are
    taken in receive order (the node's clock), the last one received is in force."""
    from ehm.nodes.command import CommandNode

    mapping = teleop_lockstep_mapping()
    with rig(CommandNode, mapping) as (node, drv, ex):
        r = TeleopRig(node, drv, ex, mapping)
        r.command_tick(0)
        ahead = TwistStamped(header=header(1000 * 10**9))
        ahead.twist.linear.x = 0.05
        r.p_twist.publish(ahead)
        r.twist(0.0, 0.01, 0.0)                                 # stamped t = 0: "backwards"
        r.wait_twist(np.array([0.0, 0.01, 0.0]))
        r.command_tick(1)
        dt = COMMAND_EVERY * PERIOD_NS / 1e9
        np.testing.assert_allclose(r.pose(1) - r.pose(0), [0.0, 0.01 * dt, 0.0], atol=1e-9)


def test_cylinder_states_nan_in_command_node_skips_the_tick():
    """A NaN state at a command tick: no setpoint for that tick (error log); the next tick is the core's."""
    from ehm.nodes.command import CommandNode

    mapping = cylinder_mapping(1.0)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    core = CommandLayer(build.build_source(sc))
    core.reset(plant.measure())
    with rig(CommandNode, mapping) as (node, drv, ex):
        ps = drv.pub(node.state_topic, JointState)
        sps = drv.sub(TOPICS["setpoints"], JointState)
        wait_connected(ex, drv, node, inputs=(node.state_topic,), outputs=(TOPICS["setpoints"],))
        js, _ = state_msgs(0, sc.names, plant)
        ps.publish(js)
        assert spin_until(ex, lambda: len(sps) >= 1, WAIT)
        bad, _ = state_msgs(COMMAND_EVERY * PERIOD_NS, sc.names, plant)
        bad.position = [math.nan]
        ps.publish(bad)
        assert spin_until_logged(ex, drv, "command", ERROR, "invalid cylinder state")
        k = 2 * COMMAND_EVERY
        js, _ = state_msgs(k * PERIOD_NS, sc.names, plant)
        ps.publish(js)
        assert spin_until(ex, lambda: len(sps) >= 2, WAIT)
        assert [m.header.stamp.nanosec for m in sps] == [0, k * PERIOD_NS]
        assert list(sps[1].position) == core.tick(tick_time(k, PERIOD_NS)).position.tolist()


# =========================================================================================================
# /ehm/setpoints -> planner
# =========================================================================================================
def _arm_planner_mapping():
    return teleop_lockstep_mapping(1.0)


BAD_SETPOINTS = {
    # id: (names, position, velocity)
    "inf_position": (["boom", "arm", "tilt"], [0.3, math.inf, 0.1], []),
    "nan_velocity": (["boom", "arm", "tilt"], [0.3, 0.3, 0.1], [0.0, math.nan, 0.0]),
    "short_position": (["boom", "arm", "tilt"], [0.3, 0.3], []),
    "long_velocity": (["boom", "arm", "tilt"], [0.3, 0.3, 0.1], [0.0, 0.0, 0.0, 0.0]),
    "empty": ([], [], []),
    "unknown_name": (["boom", "arm", "bucket"], [0.3, 0.3, 0.1], []),
    "missing_name": (["boom", "arm"], [0.3, 0.3], []),
    "duplicate_name": (["boom", "boom", "tilt"], [0.3, 0.3, 0.1], []),
}


@pytest.mark.parametrize("kind", list(BAD_SETPOINTS))
def test_setpoints_bad_rejected_plan_stays_at_rest(kind):
    """Only bad setpoints: each rejected with an error log, the plan stays at the measured start, at rest."""
    from ehm.nodes.planner import PlannerNode

    mapping = _arm_planner_mapping()
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    x0 = plant.measure().position
    names, pos, vel = BAD_SETPOINTS[kind]
    with rig(PlannerNode, mapping) as (node, drv, ex):
        ps, psp = drv.pub(node.state_topic, JointState), drv.pub(TOPICS["setpoints"], JointState)
        plans = drv.sub(TOPICS["planned"], CylinderTrajectory)
        wait_connected(ex, drv, node, inputs=(TOPICS["setpoints"], node.state_topic),
                       outputs=(TOPICS["planned"],))
        n_ticks = 2 * COMMAND_EVERY // PLANNER_EVERY + 1          # two command periods and one more tick
        for i in range(n_ticks):
            k = i * PLANNER_EVERY
            if k % COMMAND_EVERY == 0:
                psp.publish(joint_state_msg(k * PERIOD_NS, names, pos, vel))
            js, _ = state_msgs(k * PERIOD_NS, sc.names, plant)
            ps.publish(js)
            assert spin_until(ex, lambda: len(plans) >= i + 1, WAIT), f"no plan for tick {k}"
        assert node.errors == 3
        assert spin_until_logged(ex, drv, "planner", ERROR, "rejected setpoint")
        for m in plans:
            assert list(m.position) == x0.tolist() and list(m.velocity) == [0.0] * 3
            assert list(m.acceleration) == [0.0] * 3


def test_setpoint_beyond_stroke_clipped_to_stroke():
    """A setpoint beyond the stroke: the plan stays within [0, stroke] and the planner logs an error."""
    from ehm.nodes.planner import PlannerNode

    mapping = cylinder_mapping(1.0, plant={"initial_position": [0.45]})
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    s = stroke(plant)
    with rig(PlannerNode, mapping) as (node, drv, ex):
        ps, psp = drv.pub(node.state_topic, JointState), drv.pub(TOPICS["setpoints"], JointState)
        plans = drv.sub(TOPICS["planned"], CylinderTrajectory)
        wait_connected(ex, drv, node, inputs=(TOPICS["setpoints"], node.state_topic),
                       outputs=(TOPICS["planned"],))
        n_ticks = 60                                    # 0.6 s: enough to cover the 0.05 m to the end stop
        for i in range(n_ticks):
            k = i * PLANNER_EVERY
            if k % COMMAND_EVERY == 0:
                psp.publish(joint_state_msg(k * PERIOD_NS, sc.names, s + 0.4, [0.0]))
            js, _ = state_msgs(k * PERIOD_NS, sc.names, plant)
            ps.publish(js)
            assert spin_until(ex, lambda: len(plans) >= i + 1, WAIT), f"no plan for tick {k}"
        x = np.array([m.position[0] for m in plans])
        assert x[-1] > plant.measure().position[0]          # it did move towards the end stop
        # (1e-12: the planner lands on its target to round-off)
        assert np.all(x <= s[0] + 1e-12) and np.all(x >= 0.0), f"planned up to {x.max():.3f} m, stroke {s[0]} m"
        assert spin_until_logged(ex, drv, "planner", ERROR, "stroke")


def test_setpoint_stamp_backwards_ignored():
    """A setpoint stamped for an earlier command tick is ignored: the plan equals the core's with the last
    valid target held (the planner waits node.lockstep_timeout for the setpoint of the tick, then goes on)."""
    from ehm.nodes.planner import PlannerNode

    mapping = cylinder_mapping(1.0)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    core = PlanningLayer(build.build_planner(sc), sc.names, sc.command.reference_hold, 1.0 / sc.rates.command)
    core.reset(plant.measure())
    with rig(PlannerNode, mapping, {"lockstep_timeout": LOCKSTEP_TIMEOUT}) as (node, drv, ex):
        ps, psp = drv.pub(node.state_topic, JointState), drv.pub(TOPICS["setpoints"], JointState)
        plans = drv.sub(TOPICS["planned"], CylinderTrajectory)
        wait_connected(ex, drv, node, inputs=(TOPICS["setpoints"], node.state_topic),
                       outputs=(TOPICS["planned"],))
        expected = []
        for i in range(3 * COMMAND_EVERY // PLANNER_EVERY):
            k = i * PLANNER_EVERY
            t = tick_time(k, PERIOD_NS)
            if k == 0:
                psp.publish(joint_state_msg(0, sc.names, [0.2], [0.0]))
                core.set_setpoint(t, Setpoint(sc.names, [0.2], [0.0]))
            elif k % COMMAND_EVERY == 0:       # stamped at t = 0 again (backwards), a different target
                psp.publish(joint_state_msg(0, sc.names, [0.45], [0.0]))
            js, _ = state_msgs(k * PERIOD_NS, sc.names, plant)
            ps.publish(js)
            expected.append(core.tick(t))
            assert spin_until(ex, lambda: len(plans) >= i + 1, WAIT), f"no plan for tick {k}"
        for m, e in zip(plans, expected, strict=True):
            assert list(m.position) == e.position.tolist() and list(m.velocity) == e.velocity.tolist()
        assert spin_until_logged(ex, drv, "planner", ERROR, "no setpoint for tick")


def test_planner_recovers_after_nan_first_state():
    """A NaN first state: logged; the planner initialises from the next valid state and keeps publishing."""
    from ehm.nodes.planner import PlannerNode

    mapping = cylinder_mapping(1.0)
    sc = scenario_from_mapping(mapping)
    plant = build.build_plant(sc.plant)
    with rig(PlannerNode, mapping, {"lockstep_timeout": LOCKSTEP_TIMEOUT}) as (node, drv, ex):
        ps, psp = drv.pub(node.state_topic, JointState), drv.pub(TOPICS["setpoints"], JointState)
        plans = drv.sub(TOPICS["planned"], CylinderTrajectory)
        wait_connected(ex, drv, node, inputs=(TOPICS["setpoints"], node.state_topic),
                       outputs=(TOPICS["planned"],))
        for i in range(6):
            k = i * PLANNER_EVERY
            if k % COMMAND_EVERY == 0:
                psp.publish(joint_state_msg(k * PERIOD_NS, sc.names, [0.2], [0.0]))
            js, _ = state_msgs(k * PERIOD_NS, sc.names, plant)
            if i == 0:
                js.position = [math.nan]
            ps.publish(js)
            spin_until(ex, lambda: len(plans) >= i, 0.2)      # let it process (bounded wait)
        assert spin_until_logged(ex, drv, "planner", ERROR, "cannot initialise")
        assert spin_until(ex, lambda: len(plans) >= 5, 2.0), f"{len(plans)} plans after 6 state messages"
        assert all(math.isfinite(m.position[0]) for m in plans)


# =========================================================================================================
# /ehm/planned, /ehm/cylinder_states, /ehm/hydraulics -> controller
# =========================================================================================================
class ControllerRig:
    def __init__(self, node, drv, ex, mapping):
        self.node, self.drv, self.ex = node, drv, ex
        self.sc = sc = scenario_from_mapping(mapping)
        self.plant = build.build_plant(sc.plant)
        self.names = sc.names
        self.p_state = drv.pub(TOPICS["cylinder_states"], JointState)
        self.p_hyd = drv.pub(TOPICS["hydraulics"], HydraulicState)
        self.p_plan = drv.pub(TOPICS["planned"], CylinderTrajectory)
        self.cmds = drv.sub(TOPICS["valve_commands"], ValveCommand)
        wait_connected(ex, drv, node, inputs=(TOPICS["planned"], TOPICS["cylinder_states"], TOPICS["hydraulics"]),
                       outputs=(TOPICS["valve_commands"],))
        self.planner = PlanningLayer(build.build_planner(sc), sc.names)
        self.planner.reset(self.plant.measure())
        self.planner.set_setpoint(0.0, Setpoint(sc.names, [0.2], [0.0]))

    def good_plan(self, k: int):
        return planned_msg(k * PERIOD_NS, self.names, self.planner.tick(tick_time(k, PERIOD_NS)))

    def tick(self, k: int, plan=None, js=None, hs=None, wait: float = WAIT) -> np.ndarray:
        """Publish plan (if any), state and hydraulics of tick k, wait for the command, step the plant."""
        if plan is not None:
            self.p_plan.publish(plan)
        js0, hs0 = state_msgs(k * PERIOD_NS, self.names, self.plant)
        self.p_state.publish(js if js is not None else js0)
        self.p_hyd.publish(hs if hs is not None else hs0)
        assert spin_until(self.ex, lambda: len(self.cmds) >= k + 1, wait), f"no valve command for tick {k}"
        u = np.array(self.cmds[-1].command)
        self.plant.step(u, 1e-3)
        return u


def _bad_plan(kind: str, names, sample_msg):
    m = sample_msg
    if kind == "nan_position":
        m.position = [math.nan]
    elif kind == "inf_velocity_max":
        m.velocity_max = [math.inf]
    elif kind == "wrong_length":
        m.acceleration = [0.0, 0.0]
    elif kind == "unknown_name":
        m.name = ["boom"]
    elif kind == "empty":
        m.name, m.position = [], []
    return m


PLAN_KINDS = ["nan_position", "inf_velocity_max", "wrong_length", "unknown_name", "empty"]


@pytest.mark.parametrize("kind", PLAN_KINDS)
def test_planned_bad_rejected_then_neutral_when_stale(kind):
    """After one valid plan only bad plans come: each is rejected (error log), the controller goes on with
    the last valid plan until it is older than node.input_timeout, then the valves are neutral."""
    from ehm.nodes.controller import ControllerNode

    mapping = cylinder_mapping(1.0)
    input_timeout = 0.02                                  # [s] sim time
    with rig(ControllerNode, mapping, {"lockstep_timeout": LOCKSTEP_TIMEOUT,
                                       "input_timeout": input_timeout}) as (node, drv, ex):
        r = ControllerRig(node, drv, ex, mapping)
        us = []
        for k in range(35):
            plan = None
            if k % PLANNER_EVERY == 0:
                plan = r.good_plan(k) if k == 0 else _bad_plan(kind, r.names, r.good_plan(k))
            us.append(r.tick(k, plan)[0])
        u = np.array(us)
        stale_from = int(round(input_timeout * 1e3)) + 1   # first tick with a plan older than input_timeout
        assert np.all(u[stale_from:] == 0.0) and np.any(u[:stale_from] != 0.0)
        assert np.all(np.isfinite(u))
        assert spin_until_logged(ex, drv, "controller", ERROR, "rejected planned sample")
        assert spin_until_logged(ex, drv, "controller", ERROR, "plan stale", "valves neutral")


def test_planned_bad_first_plan_gives_neutral_valves():
    """The very first plan is NaN: rejected; after node.lockstep_timeout the controller goes on without a
    plan, i.e. with neutral valves (no valid plan held)."""
    from ehm.nodes.controller import ControllerNode

    mapping = cylinder_mapping(1.0)
    with rig(ControllerNode, mapping, {"lockstep_timeout": LOCKSTEP_TIMEOUT}) as (node, drv, ex):
        r = ControllerRig(node, drv, ex, mapping)
        us = [r.tick(k, _bad_plan("nan_position", r.names, r.good_plan(k)) if k % PLANNER_EVERY == 0 else None,
                     wait=2.0) for k in range(12)]
        assert np.all(np.array(us) == 0.0)


def _bad_feedback(kind: str, js, hs):
    if kind == "state_inf_position":
        js.position = [math.inf]
    elif kind == "state_wrong_length":
        js.velocity = [0.0, 0.0]
    elif kind == "state_unknown_name":
        js.name = ["stick"]
    elif kind == "hydraulics_nan_head_pressure":
        hs.head_pressure = [math.nan]
    elif kind == "hydraulics_missing_rod_pressure":
        hs.rod_pressure = []
    elif kind == "hydraulics_duplicate_name":
        hs.name = ["cylinder", "cylinder"]
        hs.head_pressure, hs.rod_pressure = list(hs.head_pressure) * 2, list(hs.rod_pressure) * 2
    return js, hs


@pytest.mark.parametrize("kind", ["state_inf_position", "state_wrong_length", "state_unknown_name",
                                  "hydraulics_nan_head_pressure", "hydraulics_missing_rod_pressure",
                                  "hydraulics_duplicate_name"])
def test_feedback_bad_gives_neutral_for_that_tick(kind):
    """Bad feedback at one tick: that tick's valve command is neutral (error log); control resumes next tick."""
    from ehm.nodes.controller import ControllerNode

    mapping = cylinder_mapping(1.0)
    bad_k = 5
    with rig(ControllerNode, mapping, {"lockstep_timeout": LOCKSTEP_TIMEOUT}) as (node, drv, ex):
        r = ControllerRig(node, drv, ex, mapping)
        us = []
        for k in range(12):
            plan = r.good_plan(k) if k % PLANNER_EVERY == 0 else None
            js = hs = None
            if k == bad_k:
                js, hs = _bad_feedback(kind, *state_msgs(k * PERIOD_NS, r.names, r.plant))
            us.append(r.tick(k, plan, js, hs))
        u = np.array(us)[:, 0]
        assert u[bad_k] == 0.0
        assert np.all(u[:bad_k] != 0.0) and np.all(u[bad_k + 1:] != 0.0) and np.all(np.isfinite(u))
        assert spin_until_logged(ex, drv, "controller", ERROR, "invalid feedback", "valves neutral")


def test_hydraulics_nan_supply_and_flows_do_not_poison_the_controller():
    """NaN supply pressure and port flows (fields the controller may fall back on) at one tick: the commands
    stay finite and equal those of a controller that never saw the NaN (ARC falls back to its nominal Ps)."""
    from ehm.nodes.controller import ControllerNode

    mapping = cylinder_mapping(1.0)
    sc = scenario_from_mapping(mapping)
    bad_k = 3
    with rig(ControllerNode, mapping, {"lockstep_timeout": LOCKSTEP_TIMEOUT}) as (node, drv, ex):
        r = ControllerRig(node, drv, ex, mapping)
        ref_ctrl = ControlLayer(build.build_controller(sc), sc.names)
        ref_ctrl.reset(r.plant.measure())
        ref_plan = PlanningLayer(build.build_planner(sc), sc.names)
        ref_plan.reset(r.plant.measure())
        ref_plan.set_setpoint(0.0, Setpoint(sc.names, [0.2], [0.0]))
        for k in range(15):
            t = tick_time(k, PERIOD_NS)
            plan = r.good_plan(k) if k % PLANNER_EVERY == 0 else None
            if plan is not None:
                ref_ctrl.set_plan(t, ref_plan.tick(t))
            meas = r.plant.measure()
            meas_ref = meas
            js = hs = None
            if k == bad_k:
                js, hs = state_msgs(k * PERIOD_NS, r.names, r.plant)
                hs.supply_pressure = math.nan
                hs.head_flow, hs.rod_flow = [math.nan], [math.inf]
                meas_ref = type(meas)(meas.position, meas.velocity, meas.head_pressure, meas.rod_pressure,
                                      supply_pressure=math.nan, tank_pressure=meas.tank_pressure)
            _, out = ref_ctrl.tick(t, meas_ref, 1e-3)
            u = r.tick(k, plan, js, hs)
            assert np.all(np.isfinite(u)), f"tick {k}: {u}"
            assert u.tolist() == np.asarray(out.command, dtype=float).tolist(), f"tick {k}"


def test_plan_stamp_backwards_ignored():
    """A plan stamped for an earlier tick is ignored: the commands equal those of the core controller that
    only got the valid plans (after node.lockstep_timeout it continues with the last valid plan)."""
    from ehm.nodes.controller import ControllerNode

    mapping = cylinder_mapping(1.0)
    sc = scenario_from_mapping(mapping)
    with rig(ControllerNode, mapping, {"lockstep_timeout": LOCKSTEP_TIMEOUT}) as (node, drv, ex):
        r = ControllerRig(node, drv, ex, mapping)
        ref_ctrl = ControlLayer(build.build_controller(sc), sc.names)
        ref_ctrl.reset(r.plant.measure())
        first = r.planner.tick(0.0)
        for k in range(20):
            t = tick_time(k, PERIOD_NS)
            plan = None
            if k == 0:
                plan = planned_msg(0, r.names, first)
                ref_ctrl.set_plan(t, first)
            elif k == PLANNER_EVERY:               # stamped t = 0 again, and far away from the first one
                stale = planned_msg(0, r.names, first)
                stale.position = [0.45]
                plan = stale
            _, out = ref_ctrl.tick(t, r.plant.measure(), 1e-3)
            u = r.tick(k, plan)
            assert u.tolist() == np.asarray(out.command, dtype=float).tolist(), f"tick {k}"
        assert spin_until_logged(ex, drv, "controller", ERROR, "no plan for tick")


# =========================================================================================================
# /ehm/valve_commands -> actuation
# =========================================================================================================
class ActuationRig:
    def __init__(self, node, drv, ex, mapping):
        self.node, self.drv, self.ex = node, drv, ex
        sc = scenario_from_mapping(mapping)
        self.names = sc.names
        self.ref = build.build_plant(sc.plant)
        self.p_cmd = drv.pub(TOPICS["valve_commands"], ValveCommand)
        self.states = drv.sub(TOPICS["cylinder_states"], JointState)
        assert spin_until(ex, lambda: len(self.states) >= 1, WAIT), "the lockstep did not start"

    def tick(self, k: int, msg, u_expected) -> None:
        if msg is not None:
            self.p_cmd.publish(msg)
        self.ref.step(np.atleast_1d(np.asarray(u_expected, dtype=float)), 1e-3)
        assert spin_until(self.ex, lambda: len(self.states) >= k + 2, WAIT), f"no state for tick {k + 1}"
        assert list(self.states[-1].position) == self.ref.measure().position.tolist(), f"tick {k + 1}"


def _actuation(mapping):
    from ehm.nodes.actuation import ActuationNode

    return rig(ActuationNode, mapping, {"wait_for": [f"{TOPICS['cylinder_states']}:1"], "settle_time": 0.05,
                                        "lockstep_timeout": 0.2})


BAD_COMMANDS = {
    "inf": (["cylinder"], [math.inf], "spool"),
    "wrong_length": (["cylinder"], [0.3, 0.3], "spool"),
    "empty": ([], [], "spool"),
    "duplicate_name": (["cylinder", "cylinder"], [0.3, 0.3], "spool"),
    "unknown_mode": (["cylinder"], [0.3], "torque"),
}


@pytest.mark.parametrize("kind", list(BAD_COMMANDS))
def test_valve_command_bad_rejected_neutral(kind):
    """A bad valve command at one tick counts as none: the plant steps with neutral valves (error log)."""
    mapping = cylinder_mapping(0.05)
    names, cmd, mode = BAD_COMMANDS[kind]
    with _actuation(mapping) as (node, drv, ex):
        r = ActuationRig(node, drv, ex, mapping)
        for k in range(8):
            if k == 4:
                r.tick(k, valve_msg(k * PERIOD_NS, names, cmd, mode), 0.0)
            else:
                r.tick(k, valve_msg(k * PERIOD_NS, ["cylinder"], [0.3], "spool"), 0.3)
        assert node._errors == 1
        assert spin_until_logged(ex, drv, "actuation", ERROR, "rejected valve command")


def test_valve_command_beyond_saturation_clipped():
    """A spool command of ±1e6 drives the plant exactly as the saturation value ±1 (clipped, no blow-up)."""
    mapping = cylinder_mapping(0.05)
    with _actuation(mapping) as (node, drv, ex):
        r = ActuationRig(node, drv, ex, mapping)
        for k in range(10):
            big = 1e6 if k < 5 else -1e6
            r.tick(k, valve_msg(k * PERIOD_NS, ["cylinder"], [big], "spool"), math.copysign(1.0, big))
        assert np.all(np.isfinite(r.states[-1].effort))


def test_valve_command_stamp_backwards_or_future_ignored():
    """Commands stamped for a past tick (or a future one) do not advance the plant; the right one does."""
    mapping = cylinder_mapping(0.05)
    with _actuation(mapping) as (node, drv, ex):
        r = ActuationRig(node, drv, ex, mapping)
        for k in range(3):
            r.tick(k, valve_msg(k * PERIOD_NS, ["cylinder"], [0.3], "spool"), 0.3)
        r.p_cmd.publish(valve_msg(0, ["cylinder"], [-1.0], "spool"))                  # backwards
        r.p_cmd.publish(valve_msg(50 * PERIOD_NS, ["cylinder"], [-1.0], "spool"))     # future
        assert spin_until_logged(ex, drv, "actuation", ERROR, "future tick")
        assert len(r.states) == 4                                                    # not advanced
        for k in range(3, 6):
            r.tick(k, valve_msg(k * PERIOD_NS, ["cylinder"], [0.3], "spool"), 0.3)


# =========================================================================================================
# Scenario / parameter files: GraphRun, scripts/run.py and the nodes refuse to start, naming the key
# =========================================================================================================
def _arm_square():
    return expand_variants(load_scenario_mapping(SCEN / "arm_square.yaml"))["C1"]


def _without(mapping, *path):
    m = deep_merge(mapping, {})
    d = m
    for p in path[:-1]:
        d = d[p]
    del d[path[-1]]
    return m


BAD_SCENARIOS = {
    # id: (mapping factory, words the error must contain)
    "negative_v_max": (lambda: cylinder_mapping(planner={"v_max": [-0.2]}), ["planner", "v_max"]),
    "v_min_not_negative": (lambda: cylinder_mapping(planner={"v_min": [0.0]}), ["planner", "v_min"]),
    "negative_a_max": (lambda: cylinder_mapping(planner={"a_max": [-1.0]}), ["planner", "a_max"]),
    "bounds_wrong_length": (lambda: cylinder_mapping(planner={"v_min": [-0.2, -0.2]}), ["planner"]),
    "unknown_controller": (lambda: cylinder_mapping(controller={"kind": "mpc"}), ["controller.kind", "mpc"]),
    "missing_key": (lambda: _without(cylinder_mapping(), "planner", "a_min"), ["planner.a_min", "missing"]),
    "unknown_key": (lambda: cylinder_mapping(planner={"vmax": [0.2]}), ["planner.vmax", "unknown"]),
    "non_numeric": (lambda: cylinder_mapping(planner={"a_max": ["fast"]}), ["planner.a_max[0]", "number"]),
    "non_finite": (lambda: cylinder_mapping(duration=math.inf), ["duration", "finite"]),
    "negative_duration": (lambda: cylinder_mapping(duration=-1.0), ["duration"]),
    "controller_gain_negative": (lambda: cylinder_mapping(controller={"overrides": {"k1": -1.0}}), ["k1"]),
    "controller_unknown_gain": (lambda: cylinder_mapping(controller={"overrides": {"k9": 1.0}}), ["k9", "unknown"]),
    "initial_position_beyond_stroke": (lambda: cylinder_mapping(plant={"initial_position": [0.9]}),
                                       ["plant", "position"]),
    "profile_beyond_stroke": (lambda: cylinder_mapping(command={"profile": {"positions": [0.05, 0.9, 0.05]}}),
                              ["command.profile", "positions[1]", "stroke"]),
    "rates_not_integer_ratio": (lambda: cylinder_mapping(rates={"planner": 300.0}), ["rates"]),
    "unreachable_task_waypoint": (lambda: deep_merge(_arm_square(), {"command": {"task": {"square": {"side_x": 5.0}}}}),
                                  ["command.task", "waypoint 1", "not reachable"]),
    "unreachable_initial_pose": (lambda: deep_merge(_arm_square(), {"plant": {"initial_pose": [9.0, 0.7, 1.5]}}),
                                 ["plant.initial_pose", "not reachable"]),
    "teleop_negative_speed": (lambda: teleop_lockstep_mapping(command={"teleop": {"max_speed_x": -1.0}}),
                              ["command.teleop", "max_speed_x"]),
    "negative_pump_flow": (lambda: deep_merge(_arm_square(), {"planner": {"pump_flow_max": -1.0}}),
                           ["planner", "pump_flow_max"]),
}


@pytest.mark.parametrize("kind", list(BAD_SCENARIOS))
def test_graphrun_rejects_invalid_scenario_naming_the_key(kind, tmp_path):
    """GraphRun validates the whole run before starting anything: ConfigError naming the key, no output."""
    from ehm.runner import GraphRun

    factory, words = BAD_SCENARIOS[kind]
    with pytest.raises(ConfigError) as info:
        GraphRun(kind, factory(), tmp_path / "out")
    msg = str(info.value)
    assert all(w in msg for w in words), msg
    assert not (tmp_path / "out").exists()


def test_run_script_exits_2_naming_the_key(tmp_path):
    """scripts/run.py with an invalid scenario file: exit code 2 and the key in the error, no bag."""
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cylinder_mapping(planner={"v_min": [0.1]})))
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(REPO / "scripts" / "run.py"), str(bad), "--out", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=60, cwd=REPO)
    assert p.returncode == 2, p.stderr
    assert "planner" in p.stderr and "v_min" in p.stderr
    assert not out.exists()


NODE_CLASSES = {"command": "CommandNode", "planner": "PlannerNode", "controller": "ControllerNode",
                "actuation": "ActuationNode"}
NODE_START_CASES = [
    *[pytest.param(n, k, id=f"{n}-{k}") for n in NODE_CLASSES
      for k in ("unknown_controller", "missing_key", "non_numeric", "rates_not_integer_ratio")],
    pytest.param("controller", "controller_gain_negative", id="controller-controller_gain_negative"),
    pytest.param("controller", "controller_unknown_gain", id="controller-controller_unknown_gain"),
    pytest.param("planner", "unreachable_initial_pose", id="planner-unreachable_initial_pose"),
    pytest.param("actuation", "unreachable_initial_pose", id="actuation-unreachable_initial_pose"),
    *[pytest.param("planner", k, id=f"planner-{k}") for k in ("negative_v_max", "v_min_not_negative", "bounds_wrong_length",
                                     "negative_pump_flow")],
    pytest.param("actuation", "initial_position_beyond_stroke", id="actuation-initial_position_beyond_stroke"),
    *[pytest.param("command", k, id=f"command-{k}")
      for k in ("profile_beyond_stroke", "unreachable_task_waypoint", "teleop_negative_speed")],
]


@pytest.mark.parametrize("node_name, kind", NODE_START_CASES)
def test_node_refuses_to_start_naming_the_key(node_name, kind):
    """A node started on an invalid scenario (as ``--params-file`` or ``ros2 run`` would give it, without
    GraphRun's check) raises ConfigError naming the same key as GraphRun; run_node makes it exit code 2."""
    import importlib

    node_cls = getattr(importlib.import_module(f"ehm.nodes.{node_name}"), NODE_CLASSES[node_name])
    factory, words = BAD_SCENARIOS[kind]
    with ros_context() as ctx:
        with pytest.raises(ConfigError) as info:
            node_cls(context=ctx, parameter_overrides=parameter_overrides({"scenario": factory()}))
        assert all(w in str(info.value) for w in words), str(info.value)


def test_node_process_exits_2_naming_the_key(tmp_path):
    """``python -m ehm.nodes.planner --ros-args --params-file bad.yaml`` exits 2, the key on stderr."""
    from ehm.rosparams import params_file
    from ehm.runner import node_env, python_executable

    f = tmp_path / "planner.yaml"
    cfg = {"scenario": cylinder_mapping(controller={"kind": "mpc"}), "node": {}}
    f.write_text(yaml.safe_dump(params_file("/**", cfg), sort_keys=False))
    p = subprocess.run([python_executable(), "-m", "ehm.nodes.planner", "--ros-args", "--params-file", str(f)],
                       capture_output=True, text=True, timeout=60, cwd=REPO, env=node_env())
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "configuration error" in p.stderr and "controller.kind" in p.stderr and "mpc" in p.stderr
