"""Stop reasons, heartbeat watch and authority check (ehm.sim.stops): pure logic, no ROS."""

from __future__ import annotations

import math

import pytest

from ehm.config import ConfigError
from ehm.sim.scenario import scenario_from_mapping
from ehm.sim.stops import HeartbeatWatch, StopReasons, authority_detail, rogue_publishers


def test_reasons_are_engaged_and_released_independently():
    s = StopReasons()
    assert not s.stopped and s.describe() == "running"
    assert s.set("estop", True, "operator e-stop")
    assert not s.set("estop", True, "operator e-stop (again)"), "a held reason: no change"
    assert s.held()["estop"] == "operator e-stop (again)", "its detail is updated"
    assert s.set("heartbeat", True, "no heartbeat for 0.6 s")
    assert s.set("estop", False)
    assert s.stopped, "the released e-stop must not hide the missing heartbeat"
    assert list(s.held()) == ["heartbeat"]
    assert s.set("heartbeat", False) and not s.stopped
    assert not s.set("heartbeat", False), "releasing a reason not held changes nothing"
    with pytest.raises(ValueError, match="unknown stop reason"):
        s.set("tired", True)


def test_reasons_are_reported_in_a_fixed_order():
    s = StopReasons()
    s.set("authority", True, "x")
    s.set("estop", True)
    assert list(s.held()) == ["estop", "authority"]
    assert s.describe() == "estop; authority: x"


def test_heartbeat_is_expired_before_the_first_beat_and_after_the_timeout():
    w = HeartbeatWatch(0.5, start=10.0)
    assert w.expired(10.0) and w.expired(10.4), "nothing moves before the first beat"
    w.beat(10.6)
    assert not w.expired(11.0) and w.expired(11.11)
    w.beat(10.0)                       # an older beat (reordered) never moves the last beat back
    assert w.last == 10.6
    assert "0.51 s" in HeartbeatWatch(0.5, 0.0).detail(0.51)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_heartbeat_timeout_must_be_positive_and_finite(bad):
    with pytest.raises(ValueError, match="heartbeat timeout"):
        HeartbeatWatch(bad, 0.0)


def test_rogue_publishers_by_name_or_fully_qualified_name():
    pubs = [("controller", "/"), ("rogue", "/"), ("controller", "/m2"), ("x", "/m1")]
    assert rogue_publishers(pubs, ["controller", "/m1/x"]) == ["/rogue"]
    assert rogue_publishers(pubs, ["/controller"]) == ["/m1/x", "/m2/controller", "/rogue"]
    assert rogue_publishers([], ["controller"]) == []
    assert authority_detail({"/a": [], "/b": ["/r"]}) == "/b has publisher(s) without authority ['/r']"


def _mapping(**operator):
    from ehm.sim.scenario import load_scenario_mapping, resolve_path

    m = load_scenario_mapping(resolve_path("config/scenarios/case1_constrained.yaml"))
    m = {k: v for k, v in m.items() if k != "variants"}
    m["operator"] = operator
    return m


def test_operator_config_is_validated():
    sc = scenario_from_mapping(_mapping(heartbeat_timeout=0.3))
    assert sc.operator.heartbeat_timeout == 0.3 and sc.operator.heartbeat_source == "teleop_keyboard"
    assert scenario_from_mapping(_mapping()).operator.heartbeat_timeout == 0.0
    with pytest.raises(ConfigError, match="heartbeat_timeout"):
        scenario_from_mapping(_mapping(heartbeat_timeout=-0.1))
    with pytest.raises(ConfigError, match="heartbeat_source"):
        scenario_from_mapping(_mapping(heartbeat_timeout=0.3, heartbeat_source=""))


def test_authority_watch_waits_for_unknown_node_names(monkeypatch):
    """At start-up the graph reports a publisher before its node's name (Fast DDS: _NODE_NAME_UNKNOWN_):
    it is not judged until its name is known (a fresh-clone CI run stopped a whole lockstep run on it), and
    counts as a rogue once it stays unknown past the grace period."""
    from types import SimpleNamespace

    import ehm.nodes.safety as safety

    pubs = {"/t": [SimpleNamespace(node_name=safety.UNKNOWN_NAME, node_namespace="_NODE_NAMESPACE_UNKNOWN_")]}
    node = SimpleNamespace(count_publishers=lambda t: len(pubs[t]), get_publishers_info_by_topic=lambda t: pubs[t])
    clock = [100.0]
    monkeypatch.setattr(safety.time, "monotonic", lambda: clock[0])
    w = safety.AuthorityWatch(node, {"/t": ("controller",)})
    assert not w.check() and w.rogues == {}, "an unknown name is not judged at once"
    pubs["/t"] = [SimpleNamespace(node_name="controller", node_namespace="/")]   # same count, name resolved
    clock[0] += 0.1
    assert not w.check() and w.rogues == {}
    pubs["/t"].append(SimpleNamespace(node_name="rogue", node_namespace="/"))
    assert w.check() and w.rogues == {"/t": ["/rogue"]}
    pubs["/t"] = [SimpleNamespace(node_name=safety.UNKNOWN_NAME, node_namespace="_NODE_NAMESPACE_UNKNOWN_")]
    assert w.check() and w.rogues == {}, "the rogue left; the unknown one is pending"
    clock[0] += safety.UNKNOWN_NAME_GRACE + 0.1
    assert w.check() and w.rogues == {"/t": ["_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"]}


def test_inactive_is_a_reason_of_its_own():
    """A managed node not active (ehm.nodes.managed) is stopped; releasing the e-stop does not activate it,
    activating it does not release an engaged e-stop."""
    s = StopReasons()
    assert s.set("inactive", True, "unconfigured") and s.set("estop", True)
    assert s.set("estop", False) and s.stopped and list(s.held()) == ["inactive"]
    assert s.set("estop", True) and s.set("inactive", False) and list(s.held()) == ["estop"]


def test_lifecycle_fault_options_are_validated():
    from ehm.config import from_mapping
    from ehm.nodes.graph import NodeOptions

    assert from_mapping(NodeOptions, {"fault_transition": "configure", "fault_kind": "fail"}).managed is False
    with pytest.raises(ConfigError, match="fault_transition"):
        from_mapping(NodeOptions, {"fault_transition": "explode"}, "node")
    with pytest.raises(ConfigError, match="fault_kind"):
        from_mapping(NodeOptions, {"fault_transition": "activate", "fault_kind": "slow"}, "node")


def test_the_managed_nodes_of_a_graph():
    """The controller is activated before the actuation node; over CAN the bridge in the actuation node's
    place is not managed."""
    from pathlib import Path

    from ehm.runner import managed_nodes
    from ehm.sim.scenario import load_scenario_mapping, resolve_scenario

    scen = Path(__file__).resolve().parents[2] / "config" / "scenarios"

    def load(name):
        m = load_scenario_mapping(scen / name)
        return scenario_from_mapping(resolve_scenario({k: v for k, v in m.items() if k != "variants"}))

    assert managed_nodes(load("case1_constrained.yaml")) == ("controller", "actuation")
    assert managed_nodes(load("case1_over_can.yaml")) == ("controller",)
