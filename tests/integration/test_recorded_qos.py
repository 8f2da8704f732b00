"""The recorded QoS is what the live graph's publishers offer (issue 20.3).

The graph runs as separate processes (scripts/run.py's runner) in real time, once with reliable QoS
and once with ``--best-effort`` (best effort on the four control topics only). While it runs, a probe
node in the test process asks the graph for every recorded topic's publishers
(``get_publishers_info_by_topic``); afterwards the bag's metadata.yaml and its MCAP channels must hold
exactly those offered profiles and type hashes.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from ehm.runner import GraphRun
from ehm.sim.scenario import deep_merge, load_scenario_mapping

pytestmark = [pytest.mark.ros, pytest.mark.timing]   # real-time graphs on the wall clock
ROOT = Path(__file__).resolve().parents[2]
CONTROL_TOPICS = {"/ehm/planned", "/ehm/valve_commands", "/ehm/cylinder_states", "/ehm/hydraulics"}


def _probe_offers(node, topics) -> dict:
    from ehm.nodes.recorder import offered_qos

    out = {}
    for topic in topics:
        infos = node.get_publishers_info_by_topic(topic)
        if infos:
            out[topic] = (sorted((yaml.safe_dump(offered_qos(i.qos_profile)) for i in infos)),
                          {str(i.topic_type_hash) for i in infos})
    return out


def _own_domain(offset: int) -> int:
    """A domain id of this run alone, away from every test worker's own (tests/conftest.py gives worker i
    base + i in 100..219): a publisher that outlives an earlier graph in discovery (a node killed at
    shutdown stays in the graph until its lease ends) must not be mistaken for one of this graph's."""
    own = int(os.environ["ROS_DOMAIN_ID"])
    return 100 + (own - 100 + offset) % 120


@pytest.mark.parametrize("best_effort", [False, True], ids=["reliable", "best_effort"])
def test_metadata_yaml_records_the_live_graphs_offered_qos(tmp_path, best_effort):
    import rclpy
    from mcap.reader import make_reader

    from ehm.nodes.common import TOPIC_TYPES

    mapping = deep_merge(load_scenario_mapping(ROOT / "config/scenarios/case1_constrained.yaml"),
                         {"mode": "realtime", "duration": 2.0})
    extra = {"all": {"best_effort": True}} if best_effort else {}
    domain = _own_domain(80 if best_effort else 40)
    g = GraphRun("qos", mapping, tmp_path / "run", record=True, executor="events", extra_node_options=extra,
                 domain_id=domain)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("qos_probe", context=ctx)
    live: dict = {}

    def hook(run, sim_time):
        # once the run is under way every publisher exists; ask again while it runs (first answer kept)
        if sim_time > 0.3:
            for topic, offer in _probe_offers(node, TOPIC_TYPES).items():
                live.setdefault(topic, offer)

    try:
        res = g.run(timeout=120, show_progress=False, hook=hook)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert res.ok, (res.died, res.exit_codes)
    assert {"/ehm/cylinder_states", "/ehm/valve_commands", "/ehm/setpoints", "/clock"} <= set(live)

    meta = yaml.safe_load((res.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    recorded = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in meta["topics_with_message_count"]}
    assert set(recorded) == set(live), "the bag holds exactly the topics that had publishers"
    for topic, (profiles, hashes) in live.items():
        tm = recorded[topic]
        assert sorted(yaml.safe_dump(p) for p in tm["offered_qos_profiles"]) == profiles, topic
        assert {tm["type_description_hash"]} == hashes, topic
        want = "best_effort" if best_effort and topic in CONTROL_TOPICS else "reliable"
        assert [p["reliability"] for p in tm["offered_qos_profiles"]] == [want] * len(profiles), topic
        for p in tm["offered_qos_profiles"]:   # nobody sets a deadline: rmw's infinite, as Jazzy writes it
            assert p["deadline"] == {"sec": 9223372036, "nsec": 854775807}, topic
    # the MCAP channels say the same as metadata.yaml
    with open(res.bag / "bag_0.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    for ch in summary.channels.values():
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == recorded[ch.topic]["offered_qos_profiles"]
        assert ch.metadata["topic_type_hash"] == recorded[ch.topic]["type_description_hash"]
