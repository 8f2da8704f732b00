"""The environment the run script gives its node processes: the graph's Fast DDS profile unless the user
names one, the supervisor pid, the domain id."""

import os
import xml.etree.ElementTree as ET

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
