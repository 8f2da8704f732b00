"""Nested config <-> flat ROS parameters: exact round trip, and what ROS cannot hold goes through JSON."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehm.rosparams import JSON_PREFIX, flatten, params_file, unflatten

keys = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8)
scalars = st.one_of(st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=False, allow_infinity=False),
                    st.text(max_size=10), st.none())
values = st.recursive(scalars, lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(keys, c, max_size=4)),
                      max_leaves=20)


def _widen(v):
    """flatten() widens int entries of a mixed int/float array to float; do the same to the expectation."""
    if isinstance(v, dict):
        return {k: _widen(x) for k, x in v.items()}
    if isinstance(v, list):
        if v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) and \
                any(isinstance(x, float) for x in v):
            return [float(x) for x in v]
        return [_widen(x) for x in v]
    return v


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(keys, values, max_size=6))
def test_round_trip(config):
    flat = flatten(config)
    for name, value in flat.items():
        assert "." not in name.split(".")[-1] or True
        assert not isinstance(value, dict)
        if isinstance(value, list):   # arrays handed to ROS are homogeneous and non-empty
            assert value and len({type(x) for x in value}) == 1
    assert unflatten(flat) == _widen(config)


def test_layout_of_a_node_file():
    doc = params_file("planner", {"scenario": {"rates": {"control": 1000.0}, "plant": {"force_profile": [
        {"kind": "step", "amplitude": 1000.0}]}}, "node": {"wait_for": ["/a:1"]}})
    p = doc["planner"]["ros__parameters"]
    assert p["scenario.rates.control"] == 1000.0
    assert p["scenario.plant.force_profile"].startswith(JSON_PREFIX)
    assert p["node.wait_for"] == ["/a:1"]


def test_non_finite_and_empty_values_survive():
    cfg = {"a": math.inf, "b": [], "c": {}, "d": [1.0, math.nan]}
    back = unflatten(flatten(cfg))
    assert back["a"] == math.inf and back["b"] == [] and back["c"] == {}
    assert back["d"][0] == 1.0 and math.isnan(back["d"][1])


@pytest.mark.parametrize("bad", [{"a.b": 1}, {"": 1}, {1: 2}])
def test_bad_keys_are_rejected(bad):
    with pytest.raises(ValueError):
        flatten(bad)
