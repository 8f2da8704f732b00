"""The environment the run script gives its node processes: the graph's Fast DDS profile unless the user
names one, the supervisor pid, the domain id."""

import os
import xml.etree.ElementTree as ET

import pytest

from ehm.config import REPO_ROOT

from ehm.runner import FASTDDS_PROFILES, node_env

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def test_fastdds_profile_is_valid_and_sets_the_nack_suppression(monkeypatch):
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    env = node_env(domain_id=17)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILES) and FASTDDS_PROFILES.is_file()
    assert env["ROS_DOMAIN_ID"] == "17" and env["EHM_SUPERVISOR_PID"] == str(os.getpid())
    root = ET.parse(FASTDDS_PROFILES).getroot()
    writers = [w for w in root.iter(f"{NS}data_writer") if w.get("is_default_profile") == "true"]
    assert len(writers) == 1
    d = writers[0].find(f"{NS}times/{NS}nackSupressionDuration")
    seconds = int(d.find(f"{NS}sec").text) + int(d.find(f"{NS}nanosec").text) * 1e-9
    assert 0.0 < seconds <= 0.1          # long enough to stay armed between 1 kHz samples, short for recovery


def test_a_users_own_profile_is_kept(monkeypatch, tmp_path):
    own = tmp_path / "mine.xml"
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
        monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
        monkeypatch.setenv(var, str(own))
        env = node_env()
        assert env[var] == str(own)
        assert env.get("FASTRTPS_DEFAULT_PROFILES_FILE", str(own)) == str(own)


def _wait_for_of(tmp_path, observers):
    import yaml

    from ehm.runner import GraphRun
    from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

    arm = next(iter(expand_variants(load_scenario_mapping(REPO_ROOT / "config/scenarios/arm_square.yaml")).values()))
    g = GraphRun("arm", deep_merge(arm, {"mode": "sim"}), tmp_path / str(len(observers)), record=False,
                 observers=observers)
    files = g._write_params()
    node = yaml.safe_load(files["actuation"].read_text())["/**"]["ros__parameters"]
    return dict(c.rsplit(":", 1) for c in node["node.wait_for"])


def test_the_live_bridge_beside_a_graph_is_counted_in_its_start_conditions(tmp_path):
    """scripts/run.py --live: the bridge subscribes before the graph starts, so its reads must be counted
    (an uncounted reader fills a count of a layer not yet matched; a fresh-clone run of the lockstep live test
    got no /ehm/controller_state at all): +1 on every layer output it reads, nothing else changes."""
    from ehm.nodes.topics import TOOL_READS, TOPICS

    base, live = _wait_for_of(tmp_path, ()), _wait_for_of(tmp_path, ("live_bridge",))
    read = {TOPICS[k] for k in TOOL_READS["live_bridge"]}
    assert set(base) <= set(live) and "/ehm/controller_state" in set(live) - set(base)   # no reader but it
    for topic in live:
        assert int(live[topic]) == int(base.get(topic, 0)) + (topic in read), topic
    from ehm.runner import GraphRun

    with pytest.raises(ValueError, match="observers: unknown tool node"):
        GraphRun("x", {}, tmp_path / "x", observers=("foxglove",))
