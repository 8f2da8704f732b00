"""Topic names under a namespace (ehm.sim.schedule, no ROS): the default namespace /ehm gives today's names,
any other puts every graph topic (and the graph's clock and tool topics) under it, and the inverse gives
the default names back; bad namespaces are refused with the rule."""

from __future__ import annotations

import pytest
import yaml

from ehm.bag import NAMESPACE_KEY, bag_namespace
from ehm.rosparams import params_file
from ehm.sim.schedule import (DEFAULT_NAMESPACE, GRAPH_GLOBAL, PORTS, TOPICS, check_namespace, in_namespace,
                              resolve_topic, to_default_namespace)


def test_default_namespace_gives_the_documented_names():
    assert DEFAULT_NAMESPACE == "/ehm"
    assert TOPICS["cylinder_states"] == "/ehm/cylinder_states"
    assert TOPICS["planner_rate_states"] == "/ehm/cylinder_states/planner_rate"
    assert TOPICS["clock"] == "/clock" and TOPICS["diagnostics"] == "/diagnostics"
    assert all(not p.name.startswith("/") or p.name in ("/clock", "/diagnostics") for p in PORTS.values())


@pytest.mark.parametrize("topic, ns, want", [
    ("/ehm/cylinder_states", "/m1", "/m1/cylinder_states"),
    ("/ehm/end_effector/desired", "/site/m1", "/site/m1/end_effector/desired"),
    ("/clock", "/m1", "/m1/clock"),
    ("/tf", "/m1", "/m1/tf"),
    ("/diagnostics", "/m1", "/diagnostics"),
    ("/clock", "/ehm", "/clock"),
    ("/ehm/estop", "/ehm", "/ehm/estop"),
    ("/ehm/estop", "/", "/estop"),
])
def test_in_namespace_and_back(topic, ns, want):
    assert in_namespace(topic, ns) == want
    assert to_default_namespace(want, ns) == topic or ns == "/"


def test_every_port_round_trips_through_a_namespace():
    for key, port in PORTS.items():
        fq = resolve_topic(port.name, "/m7")
        assert in_namespace(TOPICS[key], "/m7") == fq
        assert to_default_namespace(fq, "/m7") == TOPICS[key]
        assert fq.startswith("/m7/") or fq == "/diagnostics"
    assert set(GRAPH_GLOBAL) >= {"/clock", "/tf", "/tf_static"}


@pytest.mark.parametrize("ns, want", [("m1", "/m1"), ("/m1", "/m1"), ("/site/m_1/", "/site/m_1")])
def test_check_namespace_accepts_ros_namespaces(ns, want):
    assert check_namespace(ns) == want


@pytest.mark.parametrize("ns", ["", "/", "9lives", "/m1//x", "m-1", "a b", "/m__1"])
def test_check_namespace_refuses_with_the_rule(ns):
    with pytest.raises(ValueError, match="not a ROS namespace"):
        check_namespace(ns)


def test_bag_namespace_from_custom_data(tmp_path):
    assert bag_namespace(tmp_path) == "/ehm"      # no metadata.yaml: a bag before namespaces
    (tmp_path / "metadata.yaml").write_text(yaml.safe_dump(
        {"rosbag2_bagfile_information": {"custom_data": {NAMESPACE_KEY: "/m1"}}}))
    assert bag_namespace(tmp_path) == "/m1"


def test_params_files_are_keyed_for_any_name_and_namespace():
    doc = params_file("/**", {"node": {"executor": "single"}})
    assert list(doc) == ["/**"] and doc["/**"]["ros__parameters"] == {"node.executor": "single"}
