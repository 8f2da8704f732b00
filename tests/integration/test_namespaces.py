"""Namespaces (issue 16, item 1), with real nodes spun in-process: two lockstep graphs in different namespaces
on one ROS domain at the same time record the same bag as one graph alone in the default namespace /ehm
(every payload and stamp equal; topic names differ only by the namespace), and each graph's start-up
conditions, command authority and e-stop are its own namespace's."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from ehm.bag import bag_namespace, read_messages
from ehm.nodes.common import make_executor
from ehm.nodes.inprocess import build_graph, run_inprocess
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
#: Wall seconds a graph missing its controller is watched: far beyond the other graph's settle time (0.2 s
#: in-process), so a start counted on the other graph's subscribers would have happened by then.
NOT_STARTED_WATCH = 3.0


def _case1(duration: float) -> dict:
    runs = expand_variants(deep_merge(load_scenario_mapping(SCEN / "case1_constrained.yaml"),
                                      {"duration": duration}))
    return next(iter(runs.values()))


def _raw(bag: Path):
    from rosbags.highlevel import AnyReader

    from ehm.bag import typestore

    with AnyReader([bag], default_typestore=typestore()) as r:
        return sorted((c.topic, t, bytes(raw)) for c, t, raw in r.messages())


def _spin_until(graphs: list[dict], ctx, done, timeout: float) -> bool:
    ex = make_executor("single", context=ctx)
    nodes = [n for g in graphs for n in g.values()]
    for n in nodes:
        ex.add_node(n)
    deadline = time.monotonic() + timeout
    try:
        while not done():
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                return False
        return True
    finally:
        for g in graphs:
            if "recorder" in g:
                g["recorder"].close()
        for n in nodes:
            ex.remove_node(n)
        ex.shutdown(timeout_sec=1.0)
        for n in nodes:
            n.destroy_node()


def test_two_namespaced_graphs_on_one_domain_record_the_bag_of_one_alone(tmp_path):
    import rclpy

    mapping = _case1(0.5)
    assert run_inprocess(mapping, tmp_path / "alone", timeout=120)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        graphs = [build_graph(mapping, tmp_path / ns, context=ctx, namespace=ns) for ns in ("m1", "m2")]
        assert graphs[0]["controller"].get_fully_qualified_name() == "/m1/controller"
        assert graphs[1]["actuation"].topic("cylinder_states") == "/m2/cylinder_states"
        assert _spin_until(graphs, ctx, lambda: all(g["actuation"].done for g in graphs), timeout=240)
    finally:
        rclpy.shutdown(context=ctx)
    alone = _raw(tmp_path / "alone")
    assert len(alone) > 1000 and bag_namespace(tmp_path / "alone") == "/ehm"
    assert {t for t, _, _ in alone} >= {"/clock", "/ehm/cylinder_states", "/ehm/valve_commands"}
    for ns in ("m1", "m2"):
        bag = tmp_path / ns
        assert bag_namespace(bag) == f"/{ns}"
        raw = _raw(bag)
        assert all(t.startswith(f"/{ns}/") for t, _, _ in raw), "a topic outside the graph's namespace"
        # the same messages as alone, names differing by the namespace only (/ehm/x ↔ /m1/x, /clock ↔ /m1/clock)
        renamed = sorted((t.replace(f"/{ns}/", "/ehm/", 1) if t != f"/{ns}/clock" else "/clock", s, p)
                         for t, s, p in raw)
        assert renamed == alone, f"the bag of /{ns} differs from the graph's alone"
        # and the reader gives the default names back
        read = sorted((t, s) for t, _, s, _ in read_messages(bag))
        assert read == sorted((t, s) for t, s, _ in alone)


def test_start_conditions_and_authority_are_per_namespace(tmp_path):
    """Graph /m1 lacks its controller: its actuation node does not start on the subscribers of graph /m2
    (the same topic names in another namespace), and /m2 runs to its end; /m2's controller on
    /m2/valve_commands is no rogue for /m1's actuation node, whose authority watch sees none."""
    import rclpy

    mapping = _case1(0.3)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        a = build_graph(mapping, None, context=ctx, namespace="m1")
        a.pop("controller").destroy_node()
        b = build_graph(mapping, tmp_path / "m2", context=ctx, namespace="m2")
        t0 = time.monotonic()
        ok = _spin_until([a, b], ctx, lambda: b["actuation"].done and time.monotonic() - t0 > NOT_STARTED_WATCH,
                         timeout=240)
        assert ok
        assert b["actuation"].gate.started and not a["actuation"].gate.started
        assert a["actuation"].safety.rogues == {} and b["actuation"].safety.rogues == {}
    finally:
        rclpy.shutdown(context=ctx)
    assert any(t == "/ehm/cylinder_states" for t, _, _, _ in read_messages(tmp_path / "m2"))


def test_estop_of_one_namespace_stops_that_graph_only(tmp_path):
    """An e-stop engaged on /m1/estop holds graph /m1's valves neutral; graph /m2 runs on unaffected (its
    bag equals a run alone)."""
    import rclpy
    from std_msgs.msg import Bool

    from ehm.nodes.qos import latched_qos

    mapping = _case1(0.3)
    assert run_inprocess(mapping, tmp_path / "alone", timeout=120)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        drv = rclpy.create_node("estop_driver", context=ctx)
        pub = drv.create_publisher(Bool, "/m1/estop", latched_qos())
        pub.publish(Bool(data=True))
        a = build_graph(mapping, tmp_path / "m1", context=ctx, namespace="m1")
        b = build_graph(mapping, tmp_path / "m2", context=ctx, namespace="m2")
        assert _spin_until([a, b, {"drv": drv}], ctx, lambda: a["actuation"].done and b["actuation"].done,
                           timeout=240)
    finally:
        rclpy.shutdown(context=ctx)
    cmds = {ns: [m.command for t, _, _, m in read_messages(tmp_path / ns, ["/ehm/valve_commands"])]
            for ns in ("m1", "m2")}
    assert cmds["m1"] and all(all(c == 0.0 for c in cmd) for cmd in cmds["m1"]), "/m1 not held neutral"
    assert any(any(c != 0.0 for c in cmd) for cmd in cmds["m2"]), "/m2 stopped by /m1's e-stop"
    renamed = sorted((t.replace("/m2/", "/ehm/", 1) if t != "/m2/clock" else "/clock", s, p)
                     for t, s, p in _raw(tmp_path / "m2"))
    assert renamed == _raw(tmp_path / "alone")


def test_a_namesake_of_the_wired_controller_in_another_namespace_has_no_authority(tmp_path):
    """The actuation node of /m2 takes valve commands from /m2/controller only: a node also named
    ``controller`` but in namespace /other, publishing on /m2/valve_commands, is reported as a rogue."""
    import rclpy
    from ehm_msgs.msg import ValveCommand

    from ehm.nodes.qos import qos

    mapping = _case1(0.3)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        namesake = rclpy.create_node("controller", namespace="/other", context=ctx)
        namesake.create_publisher(ValveCommand, "/m2/valve_commands", qos())
        b = build_graph(mapping, None, context=ctx, namespace="m2")
        assert _spin_until([b, {"namesake": namesake}], ctx,
                           lambda: b["actuation"].done or b["actuation"].safety.rogues, timeout=120)
        assert b["actuation"].safety.rogues == {"/m2/valve_commands": ["/other/controller"]}
    finally:
        rclpy.shutdown(context=ctx)
