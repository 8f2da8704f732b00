"""TeleopIntegrator: exact integration of a piecewise-constant twist, speed limits, timeout hold, NaN
rejection and workspace clipping (every pose stays reachable), against closed forms and the FK/Jacobian."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm.command import TeleopIntegrator, make_setpoint_source
from ehm.config import REPO_ROOT, ConfigError, load
from test_command_fake_kinematics import STROKE, FakeKinematics, pose_vec

DT = 0.05  # s, 20 Hz command rate
PARAMS = {"max_speed_x": 0.2, "max_speed_z": 0.1, "max_pitch_rate": 0.3, "timeout": 0.5}
X_START = np.array([0.2, 0.2, 0.2])


def make(params=PARAMS, kin=None) -> TeleopIntegrator:
    tel = make_setpoint_source("teleop", params, kin or FakeKinematics())
    tel.reset(X_START)
    return tel


def test_reset_holds_the_measured_pose():
    tel = make()
    kin = tel.kinematics
    sp = tel.sample(0.0)
    np.testing.assert_allclose(sp.position, X_START)
    np.testing.assert_array_equal(sp.velocity, 0.0)
    np.testing.assert_allclose(pose_vec(sp.pose), pose_vec(kin.forward(X_START)))
    assert sp.valid and sp.message == ""
    sp2 = tel.sample(3.0)  # no command ever: hold
    np.testing.assert_allclose(sp2.position, X_START)


def test_constant_twist_integrates_exactly():
    tel = make()
    kin = tel.kinematics
    p0 = pose_vec(kin.forward(X_START))
    twist = np.array([0.05, -0.04, 0.1])
    tel.sample(0.0)
    tel.command(0.0, *twist)
    for k in range(1, 9):
        t = k * DT
        tel.command(t - 0.01, *twist)  # keep it alive (timeout 0.5 s)
        sp = tel.sample(t)
        np.testing.assert_allclose(pose_vec(sp.pose), p0 + twist * t, atol=1e-12)
        np.testing.assert_allclose(pose_vec(kin.forward(sp.position)), pose_vec(sp.pose), atol=1e-12)
        if k > 1:  # the realised twist over the last tick, mapped by the Jacobian
            np.testing.assert_allclose(kin.tool_jacobian(sp.position) @ sp.velocity, twist, atol=1e-9)
        assert sp.valid


def test_command_between_samples_is_integrated_piecewise():
    tel = make()
    p0 = pose_vec(tel.kinematics.forward(X_START))
    tel.sample(0.0)
    a, b = np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.05, -0.2])
    tel.command(0.0, *a)
    tel.command(0.03, *b)
    sp = tel.sample(0.05)
    np.testing.assert_allclose(pose_vec(sp.pose), p0 + a * 0.03 + b * 0.02, atol=1e-12)


def test_timeout_holds_the_pose():
    tel = make()
    p0 = pose_vec(tel.kinematics.forward(X_START))
    twist = np.array([0.1, 0.05, 0.0])
    tel.sample(0.0)
    tel.command(0.0, *twist)
    sp = None
    messages = []
    for k in range(1, 41):
        sp = tel.sample(k * DT)
        messages.append(sp.message)
    np.testing.assert_allclose(pose_vec(sp.pose), p0 + twist * PARAMS["timeout"], atol=1e-12)
    np.testing.assert_array_equal(sp.velocity, 0.0)
    assert sum("holding" in m for m in messages) == 1  # reported once, then silent
    np.testing.assert_array_equal(tel.twist, 0.0)
    tel.command(2.0, *twist)  # a new command resumes
    sp = tel.sample(2.0 + DT)
    np.testing.assert_allclose(pose_vec(sp.pose), p0 + twist * (PARAMS["timeout"] + DT), atol=1e-12)


@pytest.mark.parametrize("bad", [(np.nan, 0, 0), (0, np.inf, 0), (0, 0, -np.inf), ("x", 0, 0), (None, 0, 0)])
def test_non_finite_commands_are_rejected_and_the_old_one_kept(bad):
    tel = make()
    p0 = pose_vec(tel.kinematics.forward(X_START))
    tel.sample(0.0)
    tel.command(0.0, 0.1, 0.0, 0.0)
    with pytest.raises(ValueError):
        tel.command(0.02, *bad)
    with pytest.raises(ValueError):
        tel.command(np.nan, 0.1, 0.0, 0.0)
    np.testing.assert_array_equal(tel.twist, [0.1, 0.0, 0.0])
    sp = tel.sample(0.1)
    np.testing.assert_allclose(pose_vec(sp.pose), p0 + [0.01, 0.0, 0.0], atol=1e-12)


def test_absurd_speeds_are_clipped_to_the_limits():
    tel = make()
    p0 = pose_vec(tel.kinematics.forward(X_START))
    tel.sample(0.0)
    tel.command(0.0, 1e9, -1e300, 5.0)
    np.testing.assert_array_equal(tel.twist, [0.2, -0.1, 0.3])
    sp = tel.sample(0.1)
    assert "speed clipped" in sp.message
    np.testing.assert_allclose(pose_vec(sp.pose), p0 + np.array([0.2, -0.1, 0.3]) * 0.1, atol=1e-12)


@settings(deadline=None, max_examples=40)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5), st.floats(0.0, 0.3)),
                min_size=1, max_size=25))
def test_speed_limits_and_workspace_are_never_crossed(commands):
    kin = FakeKinematics()
    box = {"x_min": 1.05, "x_max": 1.6, "z_min": 0.25, "z_max": 0.6, "pitch_min": -0.3, "pitch_max": 0.3}
    tel = make(dict(PARAMS, workspace=box), kin)
    limits = np.array([0.2, 0.1, 0.3])
    t = 0.0
    prev = tel.sample(t)
    for vx, vz, wy, gap in commands:
        tel.command(t, vx, vz, wy)
        t += gap
        sp = tel.sample(t)
        p, q = pose_vec(prev.pose), pose_vec(sp.pose)
        # every axis moves between 0 and its (clipped) command, clipped to the workspace or not
        step = np.clip([vx, vz, wy], -limits, limits) * min(gap, PARAMS["timeout"])
        assert np.all(q - p >= np.minimum(step, 0) - 1e-6) and np.all(q - p <= np.maximum(step, 0) + 1e-6)
        assert np.all(np.abs(q - p) <= limits * gap + 1e-6)
        x = sp.position
        assert np.all(x >= -1e-9) and np.all(x <= STROKE + 1e-9)             # reachable
        np.testing.assert_allclose(pose_vec(kin.forward(x)), q, atol=1e-9)    # position matches pose
        if tel.params.workspace is not None and sp.valid:
            assert tel.params.workspace.contains(q)
        prev = sp


def test_moving_into_the_workspace_limit_stops_there_and_is_flagged():
    kin = FakeKinematics()
    tel = make(kin=kin)
    t = 0.0
    tel.sample(t)
    sp = None
    for _ in range(100):  # 5 s at 0.2 m/s would be 1 m: far beyond the stroke of x1
        tel.command(t, 0.2, 0.0, 0.0)
        t += DT
        sp = tel.sample(t)
        assert kin.inverse(sp.pose).reachable
    assert not sp.valid and "workspace limit" in sp.message
    assert sp.position[0] == pytest.approx(STROKE)      # boom at the end of its stroke
    np.testing.assert_allclose(sp.position[1:], X_START[1:], atol=1e-12)
    # back out: valid again, moving
    tel.command(t, -0.2, 0.0, 0.0)
    back = tel.sample(t + DT)
    assert back.valid and back.position[0] == pytest.approx(STROKE - 0.2 * DT)


def test_diagonal_push_into_the_wall_slides_along_it():
    kin = FakeKinematics()
    tel = make(kin=kin)
    tel.reset([STROKE, 0.2, 0.2])  # boom at its stroke end: +x is blocked
    p0 = tel.pose
    tel.sample(0.0)
    tel.command(0.0, 0.2, 0.1, 0.0)
    sp = tel.sample(DT)
    assert not sp.valid
    assert pose_vec(sp.pose)[1] > p0[1] + 0.5 * 0.1 * DT   # z still moves up
    assert kin.inverse(sp.pose).reachable


def test_reset_outside_the_stroke_starts_from_the_nearest_reachable_pose():
    kin = FakeKinematics()
    tel = make(kin=kin)
    tel.reset([STROKE + 0.01, 0.2, 0.2])
    sp = tel.sample(0.0)
    assert sp.position[0] == STROKE and "outside the IK limits" in sp.message
    assert kin.inverse(sp.pose).reachable


def test_outside_the_box_moves_only_towards_it():
    box = {"x_min": 1.0, "x_max": 1.6, "z_min": 0.45, "z_max": 0.6, "pitch_min": -0.3, "pitch_max": 0.3}
    tel = make(dict(PARAMS, workspace=box))  # start pose z = 0.4 is below z_min
    p0 = tel.pose
    tel.sample(0.0)
    tel.command(0.0, 0.1, -0.1, 0.0)  # forward and further down
    sp = tel.sample(DT)
    np.testing.assert_allclose(pose_vec(sp.pose), p0 + [0.1 * DT, 0.0, 0.0], atol=1e-12)  # no jump, no descent
    assert not sp.valid and "workspace box" in sp.message
    tel.command(DT, 0.0, 0.1, 0.0)  # up, towards the box
    sp = tel.sample(2 * DT)
    assert sp.valid and pose_vec(sp.pose)[1] == pytest.approx(p0[1] + 0.1 * DT)


def test_time_going_backwards_holds():
    tel = make()
    tel.sample(1.0)
    tel.command(1.0, 0.1, 0.0, 0.0)
    a = tel.sample(1.1)
    b = tel.sample(1.05)
    np.testing.assert_allclose(pose_vec(b.pose), pose_vec(a.pose))
    assert "backwards" in b.message


def test_bad_calls():
    tel = make_setpoint_source("teleop", PARAMS, FakeKinematics())
    with pytest.raises(RuntimeError, match="reset"):
        tel.sample(0.0)
    with pytest.raises(ValueError, match="shape"):
        tel.reset([0.1, 0.2])
    with pytest.raises(ValueError, match="finite"):
        tel.reset([0.1, np.nan, 0.2])
    tel.reset(X_START)
    with pytest.raises(ValueError, match="time"):
        tel.sample(np.inf)
    with pytest.raises(ValueError, match="kinematics"):
        make_setpoint_source("teleop", PARAMS)
    with pytest.raises(TypeError):
        TeleopIntegrator(PARAMS, FakeKinematics())


@pytest.mark.parametrize("change, key", [
    ({"timeout": 0.0}, "timeout"),
    ({"max_speed_x": -1.0}, "max_speed_x"),
    ({"max_pitch_rate": float("nan")}, "max_pitch_rate"),
    ({"max_speed_z": "fast"}, "max_speed_z"),
    ({"workspace": {"x_min": 2.0, "x_max": 1.0, "z_min": 0, "z_max": 1, "pitch_min": -1, "pitch_max": 1}}, "x_min"),
    ({"workspace": {"x_min": 0.0}}, "workspace.x_max"),
    ({"speed": 1.0}, "speed"),
])
def test_params_validation_names_the_key(change, key):
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("teleop", dict(PARAMS, **change), FakeKinematics())
    assert key in str(err.value)


# ---------------------------------------------------------------- with the real wheel-loader arm

ARM_YAML = REPO_ROOT / "config" / "machine" / "wheel_loader_arm.yaml"


def test_teleop_on_the_wheel_loader_arm_stays_reachable():
    if not Path(ARM_YAML).is_file():
        pytest.skip("config/machine/wheel_loader_arm.yaml not present")
    from ehm.kinematics import ArmGeometry, ArmKinematics
    arm = ArmKinematics(load(ArmGeometry, ARM_YAML, section="geometry"))
    tel = make(kin=arm)
    tel.reset(0.5 * arm.stroke)
    t = 0.0
    pitch0 = tel.sample(t).pose.pitch
    flagged = False
    for k in range(200):  # 10 s forward and up: hits the reach limit
        tel.command(t, 0.2, 0.1, 0.0)
        t += DT
        sp = tel.sample(t)
        assert sp.pose.pitch == pytest.approx(pitch0, abs=1e-6 * (k + 1))  # no uncommanded pitch drift
        assert np.all(sp.position >= 0) and np.all(sp.position <= arm.stroke)
        np.testing.assert_allclose(pose_vec(arm.forward(sp.position)), pose_vec(sp.pose), atol=1e-6)
        flagged |= not sp.valid
    assert flagged and "workspace limit" in sp.message
