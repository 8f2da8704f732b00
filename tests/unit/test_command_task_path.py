"""TaskPathSource: the task-space square through the IK, checked by FK∘IK, the Jacobian and finite
differences, plus load-time reachability errors naming the waypoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ehm.command import Setpoint, SquarePath, TaskPathParams, TaskPathSource, make_setpoint_source
from ehm.config import REPO_ROOT, ConfigError, from_mapping, load
from test_command_fake_kinematics import FakeKinematics, pose_vec

RATE = 20.0  # Hz, the seed's command rate
SQUARE = {"interpolation": "smooth",
          "square": {"corner_x": 1.15, "corner_z": 0.3, "side_x": 0.2, "side_z": 0.2, "pitch": 0.0,
                     "leg_time": 3.0}}


def ticks(duration: float) -> np.ndarray:
    return np.arange(int(round(duration * RATE)) + 1) / RATE


def test_square_waypoints_are_the_seed_square():
    sq = from_mapping(SquarePath, SQUARE["square"])
    w = np.array(sq.waypoints())
    np.testing.assert_array_equal(w[:, 0], [0.0, 3.0, 6.0, 9.0, 12.0])
    np.testing.assert_allclose(w[0, 1:], w[-1, 1:])       # closed
    sides = np.abs(np.diff(w[:, 1:3], axis=0)).sum(axis=1)
    np.testing.assert_allclose(sides, 0.2)                 # 4 legs of side length 0.2 m
    assert np.all(w[:, 3] == 0.0)                          # pitch held


@pytest.mark.parametrize("interpolation", ["smooth", "linear"])
def test_setpoints_map_back_to_the_path(interpolation):
    kin = FakeKinematics()
    src = make_setpoint_source("task", dict(SQUARE, interpolation=interpolation), kin)
    assert src.names == ("boom", "arm", "tilt") and src.duration == 12.0
    src.reset([0.1, 0.1, 0.1])
    for t in ticks(13.0):
        sp = src.sample(t)
        assert isinstance(sp, Setpoint) and sp.valid
        pose, twist = src.pose_at(t)
        np.testing.assert_allclose(pose_vec(kin.forward(sp.position)), pose, atol=1e-12)
        np.testing.assert_allclose(pose_vec(sp.pose), pose, atol=0)
        # on an edge of the square: x or z at its edge value
        on_x_edge = min(abs(pose[0] - 1.15), abs(pose[0] - 1.35)) < 1e-12
        on_z_edge = min(abs(pose[1] - 0.3), abs(pose[1] - 0.5)) < 1e-12
        assert on_x_edge or on_z_edge
        # Jacobian oracle: J(x_d)·ẋ_d = desired twist
        np.testing.assert_allclose(kin.tool_jacobian(sp.position) @ sp.velocity, twist, atol=1e-12)


@pytest.mark.parametrize("interpolation", ["smooth", "linear"])
def test_velocity_is_the_time_derivative_of_the_setpoints(interpolation):
    src = TaskPathSource(from_mapping(TaskPathParams, dict(SQUARE, interpolation=interpolation)), FakeKinematics())
    h = 1e-6
    for t in np.linspace(0.1, 11.9, 60):
        if np.min(np.abs(t - src.times)) < 1e-3:
            continue
        fd = (src.sample(t + h).position - src.sample(t - h).position) / (2 * h)
        np.testing.assert_allclose(src.sample(t).velocity, fd, atol=1e-6)


def test_smooth_timing_is_continuous_at_corners_and_linear_is_not():
    kin = FakeKinematics()
    smooth = TaskPathSource(from_mapping(TaskPathParams, SQUARE), kin)
    linear = TaskPathSource(from_mapping(TaskPathParams, dict(SQUARE, interpolation="linear")), kin)
    eps = 1e-7
    for tc in (3.0, 6.0, 9.0):
        jump_s = smooth.sample(tc + eps).velocity - smooth.sample(tc - eps).velocity
        jump_l = linear.sample(tc + eps).velocity - linear.sample(tc - eps).velocity
        assert np.max(np.abs(jump_s)) < 1e-6
        assert np.max(np.abs(jump_l)) > 0.01
    # peak tool speed of a smooth leg: 35/16 · side / leg_time
    speeds = [np.hypot(*smooth.pose_at(t)[1][:2]) for t in np.linspace(0, 12, 24001)]
    assert max(speeds) == pytest.approx(35 / 16 * 0.2 / 3.0, rel=1e-6)


def test_holds_before_start_and_after_end():
    m = {"interpolation": "smooth", "waypoints": [[1.0, 1.15, 0.3, 0.0], [2.0, 1.25, 0.4, 0.05]]}
    src = make_setpoint_source("task", m, FakeKinematics())
    a, b = src.sample(0.0), src.sample(0.999)
    np.testing.assert_array_equal(a.velocity, 0.0)
    np.testing.assert_allclose(pose_vec(a.pose), [1.15, 0.3, 0.0])
    end = src.sample(50.0)
    np.testing.assert_allclose(pose_vec(end.pose), [1.25, 0.4, 0.05])
    np.testing.assert_array_equal(end.velocity, 0.0)
    assert b.valid and end.valid


def test_unreachable_waypoint_is_named_at_load_time():
    m = {"interpolation": "linear",
         "waypoints": [[0.0, 1.15, 0.3, 0.0], [1.0, 1.25, 0.3, 0.0], [2.0, 3.0, 0.3, 0.0]]}
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("task", m, FakeKinematics())
    assert err.value.key == "task.waypoints[2]" and "not reachable" in str(err.value)


def test_leg_leaving_the_workspace_is_named_at_load_time():
    # both ends reachable (near the curved upper boundary x <= 1.5 + 0.8 (z - 0.2)^2), midpoint not
    kin = FakeKinematics()
    m = {"interpolation": "smooth", "waypoints": [[0.0, 1.49, 0.21, 0.0], [3.0, 1.69, 0.7, 0.0]]}
    for w in m["waypoints"]:
        assert kin.inverse(type(kin.forward([0, 0, 0]))(*w[1:])).reachable
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("task", m, kin)
    assert err.value.key == "task.waypoints[0]" and "from waypoint 0 to 1" in str(err.value)


def test_unreachable_square_names_the_square():
    m = {"interpolation": "smooth", "square": dict(SQUARE["square"], side_x=2.0)}
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("task", m, FakeKinematics())
    assert err.value.key == "task.square"


@pytest.mark.parametrize("mapping, key", [
    ({"interpolation": "smooth"}, "waypoints"),
    ({"interpolation": "cubic", "square": SQUARE["square"]}, "interpolation"),
    ({"interpolation": "smooth", "waypoints": [[0.0, 1.2, 0.3, 0.0]]}, "waypoints"),
    ({"interpolation": "smooth", "waypoints": [[0.0, 1.2, 0.3, 0.0], [0.0, 1.3, 0.3, 0.0]]}, "waypoints[1]"),
    ({"interpolation": "smooth", "waypoints": [[0.0, 1.2, 0.3], [1.0, 1.3, 0.3, 0.0]]}, "waypoints[0]"),
    ({"interpolation": "smooth", "waypoints": [[0.0, 1.2, float("nan"), 0.0], [1.0, 1.3, 0.3, 0.0]]},
     "waypoints[0]"),
    ({"interpolation": "smooth", "square": dict(SQUARE["square"], leg_time=0.0)}, "leg_time"),
    ({"interpolation": "smooth", "square": dict(SQUARE["square"], side_z=0.0)}, "side_z"),
    ({"interpolation": "smooth", "square": dict(SQUARE["square"], colour=1)}, "colour"),
])
def test_validation_names_the_key(mapping, key):
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("task", mapping, FakeKinematics())
    assert key in str(err.value)


def test_bad_calls():
    src = make_setpoint_source("task", SQUARE, FakeKinematics())
    for bad in (float("nan"), float("-inf"), "t"):
        with pytest.raises(ValueError, match="time"):
            src.sample(bad)
    with pytest.raises(ValueError, match="shape"):
        src.reset([0.1, 0.2])
    with pytest.raises(ValueError, match="kinematics"):
        make_setpoint_source("task", SQUARE)
    with pytest.raises(ValueError, match="unknown command mode"):
        make_setpoint_source("dance", SQUARE)


# ---------------------------------------------------------------- with the real wheel-loader arm

ARM_YAML = REPO_ROOT / "config" / "machine" / "wheel_loader_arm.yaml"


@pytest.fixture(scope="module")
def arm():
    if not Path(ARM_YAML).is_file():
        pytest.skip("config/machine/wheel_loader_arm.yaml not present")
    from ehm.kinematics import ArmGeometry, ArmKinematics
    return ArmKinematics(load(ArmGeometry, ARM_YAML, section="geometry"))


def test_seed_square_on_the_wheel_loader_arm(arm):
    m = {"interpolation": "smooth",
         "square": {"corner_x": 1.6, "corner_z": 0.7, "side_x": 0.5, "side_z": 0.5, "pitch": 1.5, "leg_time": 3.0}}
    src = make_setpoint_source("task", m, arm)
    assert src.names == ("boom", "arm", "tilt")
    prev = None
    for t in ticks(12.0):
        sp = src.sample(t)
        pose, twist = src.pose_at(t)
        assert sp.valid
        assert np.all(sp.position >= 0) and np.all(sp.position <= arm.stroke)
        np.testing.assert_allclose(pose_vec(arm.forward(sp.position)), pose, atol=1e-9)
        np.testing.assert_allclose(arm.tool_jacobian(sp.position) @ sp.velocity, twist, atol=1e-9)
        if prev is not None:  # trapezoid rule of the velocities ≈ position increment (20 Hz, smooth)
            np.testing.assert_allclose(sp.position - prev.position, 0.5 * (sp.velocity + prev.velocity) / RATE,
                                       atol=2e-4)
        prev = sp


def test_unreachable_waypoint_on_the_arm_is_named(arm):
    m = {"interpolation": "linear", "waypoints": [[0.0, 1.6, 0.7, 1.5], [1.0, 9.0, 0.7, 1.5]]}
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("task", m, arm)
    assert err.value.key == "task.waypoints[1]"
