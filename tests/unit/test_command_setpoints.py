"""Setpoint validation, the SetpointSource protocol and the mode factory."""

from __future__ import annotations

import numpy as np
import pytest

from ehm.command import (ProfileSource, Setpoint, SetpointSource, TaskPathSource, TeleopIntegrator,
                         make_setpoint_source)
from ehm.config import ConfigError
from test_command_fake_kinematics import FakeKinematics

PROFILE = {"kind": "point_to_point", "stroke": 0.5, "positions": [0.1, 0.3], "peak_velocity": 0.23, "dwell": 0.0}
TASK = {"interpolation": "smooth", "waypoints": [[0.0, 1.15, 0.3, 0.0], [2.0, 1.25, 0.4, 0.0]]}
TELEOP = {"max_speed_x": 0.2, "max_speed_z": 0.1, "max_pitch_rate": 0.3, "timeout": 0.5}


def test_setpoint_copies_and_checks_arrays():
    pos = np.array([0.1, 0.2])
    sp = Setpoint(["a", "b"], pos, [0.0, 0.0])
    pos[0] = 9.0
    assert sp.names == ("a", "b") and sp.position[0] == 0.1 and sp.valid and sp.message == ""
    with pytest.raises(ValueError, match="position"):
        Setpoint(("a", "b"), [0.1], [0.0, 0.0])
    with pytest.raises(ValueError, match="velocity"):
        Setpoint(("a",), [0.1], [np.nan])
    with pytest.raises(ValueError, match="finite"):
        Setpoint(("a",), [np.inf], [0.0])


@pytest.mark.parametrize("mode, params, cls, kin", [
    ("profile", PROFILE, ProfileSource, None),
    ("task", TASK, TaskPathSource, FakeKinematics()),
    ("teleop", TELEOP, TeleopIntegrator, FakeKinematics()),
])
def test_factory_builds_each_mode_behind_the_protocol(mode, params, cls, kin):
    src = make_setpoint_source(mode, params, kin)
    assert isinstance(src, cls) and isinstance(src, SetpointSource)
    n = len(src.names)
    src.reset(np.full(n, 0.2))
    for t in np.arange(0.0, 1.0, 0.05):
        sp = src.sample(t)
        assert sp.names == src.names and sp.position.shape == (n,) and np.all(np.isfinite(sp.velocity))


def test_factory_errors_carry_the_mode_prefix():
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("profile", dict(PROFILE, peak_velocity="fast"))
    assert err.value.key == "profile.peak_velocity"
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("teleop", {k: v for k, v in TELEOP.items() if k != "timeout"}, FakeKinematics())
    assert err.value.key == "teleop.timeout"
    with pytest.raises(ConfigError) as err:
        make_setpoint_source("task", dict(TASK, square={"corner_x": 1.0}), FakeKinematics())
    assert err.value.key == "task.square" and "task.square.corner_z" in str(err.value)
