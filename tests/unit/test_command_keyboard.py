"""KeyboardTeleop: the key -> twist state machine (pure, no terminal)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm.command import KeyboardParams, KeyboardTeleop
from ehm.command.keyboard import HELP
from ehm.config import ConfigError, from_mapping

PARAMS = {"linear_speed": 0.1, "angular_speed": 0.2, "speed_factor": 1.25, "min_linear_speed": 0.01,
          "max_linear_speed": 0.3, "min_angular_speed": 0.02, "max_angular_speed": 0.5}


def teleop() -> KeyboardTeleop:
    return KeyboardTeleop(from_mapping(KeyboardParams, PARAMS))


def test_motion_keys_latch_and_combine():
    k = teleop()
    assert k.twist == (0.0, 0.0, 0.0)
    assert k.press("w") == "move"
    assert k.twist == (0.1, 0.0, 0.0)
    k.press("r")
    assert k.twist == (0.1, 0.1, 0.0)
    k.press("d")
    assert k.twist == (0.1, 0.1, -0.2)
    k.press("s")
    k.press("f")
    k.press("a")
    assert k.twist == (-0.1, -0.1, 0.2)
    k.press("W")  # caps lock
    assert k.twist[0] == 0.1


@pytest.mark.parametrize("key", [" ", "k", "x", "\x1b", "7"])
def test_stop_and_unknown_keys_stop_everything(key):
    k = teleop()
    for c in "wra":
        k.press(c)
    assert k.press(key) == "stop"
    assert k.twist == (0.0, 0.0, 0.0)
    assert not k.quit_requested


def test_speed_keys_scale_and_are_bounded():
    k = teleop()
    k.press("w")
    k.press("a")
    assert k.press("t") == "speed_up"
    assert k.twist[0] == pytest.approx(0.1 * 1.25)
    assert k.twist[2] == pytest.approx(0.2 * 1.25)
    for _ in range(50):
        k.press("+")
    assert k.linear_speed == 0.3 and k.angular_speed == 0.5
    for _ in range(100):
        assert k.press("-") == "speed_down"
    assert k.linear_speed == 0.01 and k.angular_speed == 0.02
    k.press("=")
    k.press("g")
    assert k.linear_speed == pytest.approx(0.01)


def test_ctrl_c_quits_with_zero_twist():
    k = teleop()
    k.press("w")
    assert k.press("\x03") == "quit"
    assert k.quit_requested and k.twist == (0.0, 0.0, 0.0)


@settings(deadline=None, max_examples=60)
@given(st.text(min_size=0, max_size=60))
def test_any_key_sequence_keeps_speeds_in_bounds(keys):
    k = teleop()
    for c in keys:
        k.press(c)
        vx, vz, wy = k.twist
        assert 0.01 <= k.linear_speed <= 0.3 and 0.02 <= k.angular_speed <= 0.5
        assert abs(vx) in (0.0, k.linear_speed) and abs(vz) in (0.0, k.linear_speed)
        assert abs(wy) in (0.0, k.angular_speed)


def test_press_rejects_non_single_characters():
    k = teleop()
    for bad in ("", "ww", None, 3):
        with pytest.raises(TypeError):
            k.press(bad)


@pytest.mark.parametrize("change, key", [
    ({"speed_factor": 1.0}, "speed_factor"),
    ({"linear_speed": 0.5}, "linear_speed"),
    ({"min_angular_speed": 0.0}, "min_angular_speed"),
    ({"max_linear_speed": float("inf")}, "max_linear_speed"),
    ({"linear_speed": "fast"}, "linear_speed"),
])
def test_params_validation_names_the_key(change, key):
    with pytest.raises(ConfigError) as err:
        from_mapping(KeyboardParams, dict(PARAMS, **change))
    assert key in str(err.value)


def test_help_and_status_mention_keys_and_speeds():
    for word in ("w / s", "r / f", "a / d", "Ctrl-C", "space"):
        assert word in HELP
    k = teleop()
    k.press("w")
    assert "0.100" in k.status() and "+0.100" in k.status()
