"""The command layer's trajectory mode without ROS (ehm.command.goal_source): the scenario section, scheduled
goals checked before anything runs, the e-stop handled by the source (its clock runs on, goals refused),
and the offline loop executing the shipped arm_goal scenario's goals. Also the description node's ROS-free
parts: the publication grid and the rig's tree."""

from __future__ import annotations

import numpy as np
import pytest

from ehm.command.goal_source import TrajectoryCommandSource, goal_from_mapping
from ehm.sim.build import motion_limits
from ehm.command.trajectory_goal import ErrorCode, MotionLimits
from ehm.config import CONFIG_DIR, ConfigError
from ehm.sim import build
from ehm.sim.layers import CommandLayer
from ehm.sim.loop import ClosedLoop
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping
from ehm.signals import CylinderMeasurement

SCEN = CONFIG_DIR / "scenarios" / "arm_goal.yaml"
JOINTS = ["boom_joint", "arm_joint", "tilt_joint"]


def _mapping(**patch):
    return deep_merge(load_scenario_mapping(SCEN), patch)


def _meas(x, v=None):
    x = np.asarray(x, dtype=float)
    nan = np.full(x.size, np.nan)
    return CylinderMeasurement(x, np.zeros(x.size) if v is None else np.asarray(v, dtype=float), nan, nan)


def test_scenario_builds_a_trajectory_source_with_its_goals():
    sc = scenario_from_mapping(_mapping())
    src = build.build_source(sc, build.build_kinematics(sc.plant))
    assert isinstance(src, TrajectoryCommandSource)
    assert [g.at for g in src.goals] == [0.5, 7.0]
    assert src.goals[0].goal.joint_names == tuple(JOINTS)
    assert motion_limits(sc) == MotionLimits.of(sc.planner)


@pytest.mark.parametrize("goal, key, words", [
    ({"joint_names": ["boom", "arm"], "points": [{"time_from_start": 1.0, "positions": [0.1, 0.1]}]},
     "command.trajectory.goals[0]", "INVALID_JOINTS"),
    ({"joint_names": ["boom", "arm", "tilt"], "points": [{"time_from_start": 1.0, "positions": [0.1, 0.9, 0.1]}]},
     "command.trajectory.goals[0]", "UNREACHABLE"),
    ({"joint_names": ["boom", "arm", "tilt"], "points": [{"time_from_start": 0.1, "positions": [0.1, 0.1, 0.1]}]},
     "command.trajectory.goals[0]", "planner's bounds"),
    ({"joint_names": ["boom", "arm", "tilt"], "points": [{"time": 1.0, "positions": [0.1, 0.1, 0.1]}]},
     "command.trajectory.goals[0].goal.points[0].time", "unknown key"),
])
def test_bad_scheduled_goal_is_a_config_error_naming_it(goal, key, words):
    m = _mapping()
    m["command"]["trajectory"]["goals"] = [{"at": 0.5, "goal": goal}]
    with pytest.raises(ConfigError) as ei:
        ClosedLoop(scenario_from_mapping(m))
    assert ei.value.key == key and words in str(ei.value), str(ei.value)


def test_second_goal_is_checked_from_where_the_first_ends():
    """The second scheduled goal is checked from the first one's end: a goal reachable from there in its time
    passes, the same goal with too short a time is refused as too fast (it is from the first goal's end)."""
    m = _mapping()
    m["command"]["trajectory"]["goals"][1]["goal"]["points"][0]["time_from_start"] = 0.3
    with pytest.raises(ConfigError) as ei:
        ClosedLoop(scenario_from_mapping(m))
    assert ei.value.key == "command.trajectory.goals[1]" and "planner's bounds" in str(ei.value)


def test_goals_out_of_order_refused():
    m = _mapping()
    m["command"]["trajectory"]["goals"][1]["at"] = 0.1
    with pytest.raises(ConfigError, match="order of their times"):
        ClosedLoop(scenario_from_mapping(m))


def test_estop_is_handled_by_the_source_and_its_clock_runs_on():
    """CommandLayer.pause with a trajectory source: the source holds the measured positions and refuses goals
    (ESTOP); its clock is not stopped (goal times stay on the graph's clock); release accepts goals again."""
    sc = scenario_from_mapping(_mapping())
    kin = build.build_kinematics(sc.plant)
    layer = CommandLayer(build.build_source(sc, kin), kin)
    x0 = build.initial_position(sc.plant)
    layer.reset(_meas(x0))
    goal = goal_from_mapping({"joint_names": ["boom", "arm", "tilt"],
                              "points": [{"time_from_start": 2.0, "positions": (x0 + 0.02).tolist()}]})
    r = layer.source.executor.submit(goal, 0.0)
    assert r.accepted
    layer.observe(0.05, _meas(x0))
    layer.tick(0.05)
    x_meas = x0 + 0.001
    layer.pause(0.1, _meas(x_meas))
    assert layer.paused and layer.source_time(5.0) == 5.0
    (res,) = layer.source.take_results()
    assert res.error_code == ErrorCode.ESTOP
    sp = layer.tick(0.15)
    np.testing.assert_allclose(sp.position, x_meas) and np.testing.assert_array_equal(sp.velocity, 0.0)
    refused = layer.source.executor.submit(goal, 0.2)
    assert not refused.accepted and refused.error_code == ErrorCode.ESTOP
    layer.resume(0.3, _meas(x_meas))
    assert not layer.paused
    assert layer.source.executor.submit(goal, 0.35).accepted


def test_offline_loop_executes_the_scheduled_goals():
    """arm_goal cut at 6 s: the first goal (joint space, 5 s from t = 0.5 s) ends SUCCESSFUL, within the
    default goal tolerance, at a command tick after its last point; the arm is at its last point."""
    sc = scenario_from_mapping(_mapping(duration=6.2))
    cl = ClosedLoop(sc)
    rd = cl.run()
    src = cl.command.source
    assert [(i, r.accepted) for i, r in src.take_events()] == [(0, True)]
    (res,) = src.take_results()
    assert res.error_code == ErrorCode.SUCCESSFUL and 5.5 <= res.time <= 6.2
    tol = src.executor.params.joint.goal_position
    assert np.all(np.abs(res.final_error_position) <= tol)
    q_end = cl.kinematics.joint_angles(rd.x[-1])
    np.testing.assert_allclose(q_end, [0.70, -1.70, 0.05], atol=tol)
    # the planner's bounds held throughout
    lim = motion_limits(sc)
    assert np.all(rd.vp <= np.array(lim.v_max) + 1e-9) and np.all(rd.vp >= np.array(lim.v_min) - 1e-9)


def test_publication_grid():
    from ehm.description.view import Grid

    g = Grid(50.0)
    stamps = [k * 1_000_000 for k in range(0, 101)]         # 1 kHz states over 0.1 s
    taken = []
    for ns in stamps:
        if g.due(ns):
            g.take(ns)
            taken.append(ns)
    assert taken == [0, 20_000_000, 40_000_000, 60_000_000, 80_000_000, 100_000_000]


def test_rig_tree_urdf_and_transforms():
    """The rig's URDF parses (urdf_parser_py) with the stroke as the prismatic joint's limits; the rod's
    transform moves by exactly the rod extension; its joint state is x, ẋ, F."""
    from urdf_parser_py.urdf import URDF

    from ehm.description.rig import RigMarkers, load_rig
    from ehm.description.markers import MarkerParams
    from ehm.description.urdf import to_urdf
    from ehm.config import from_mapping, load
    from ehm.plant import CylinderPlantParams

    runs = expand_variants(load_scenario_mapping(CONFIG_DIR / "scenarios" / "case1_constrained.yaml"))
    sc = scenario_from_mapping(next(iter(runs.values())))
    plant = from_mapping(CylinderPlantParams, build.plant_mapping(sc.plant), "plant")
    visual = CONFIG_DIR / "description" / "visual.yaml"
    tree = load_rig(plant, visual, 0.2)
    robot = URDF.from_xml_string(to_urdf(tree, "rig", "test"))
    (j,) = [j for j in robot.joints if j.type == "prismatic"]
    assert j.name == "cylinder" and (j.limit.lower, j.limit.upper) == (0.0, plant.geometry.stroke)
    assert j.limit.velocity == 0.2
    a, b = tree.transforms(0.1)[0], tree.transforms(0.3)[0]
    assert b.translation[2] - a.translation[2] == pytest.approx(0.2, abs=1e-12)
    js = tree.joint_values([0.1], [0.05], [1000.0])
    assert (js.name, js.position, js.velocity, js.effort) == (("cylinder",), (0.1,), (0.05,), (1000.0,))
    ms = RigMarkers(tree, load(MarkerParams, visual, "markers")).markers([0.1])
    assert {m.ns for m in ms} == {"cylinders", "payload"}
    payload = [m for m in ms if m.ns == "payload"][0]
    assert payload.position[2] == pytest.approx(plant.geometry.stroke + 0.1 + tree.visual.payload_radius)
