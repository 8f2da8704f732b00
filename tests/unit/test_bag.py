"""BagWriter: readable by AnyReader and mcap; a writer killed with SIGKILL loses at most ~1 chunk (≪ 1 s
at the graph's rates) and bag_recover salvages the rest; write errors never raise into the caller."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from ehm.bag import BagWriter, qos_profile, read_messages, recover, typestore

RATE_HZ = 1000          # messages per second per topic, as the control-rate topics
TOPICS = ("/clock", "/ehm/cylinder_states", "/ehm/hydraulics", "/ehm/valve_commands", "/ehm/controller_state")


def _clock_bytes(ns: int) -> bytes:
    ts = typestore()
    Clock, Time = ts.types["rosgraph_msgs/msg/Clock"], ts.types["builtin_interfaces/msg/Time"]
    return bytes(ts.serialize_cdr(Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)), "rosgraph_msgs/msg/Clock"))


def test_write_read_and_metadata(tmp_path):
    bag = tmp_path / "b"
    with BagWriter(bag) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(100):
            w.write("/clock", k * 10**6, _clock_bytes(k * 10**6))
    msgs = list(read_messages(bag))
    assert len(msgs) == 100
    assert [t for _, _, t, _ in msgs] == [k * 10**6 for k in range(100)]
    assert msgs[-1][3].clock.nanosec == 99 * 10**6
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 100 and meta["storage_identifier"] == "mcap"
    assert meta["topics_with_message_count"][0]["topic_metadata"]["type"] == "rosgraph_msgs/msg/Clock"


def test_refuses_non_empty_dir_and_unknown_type(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "x").write_text("x")
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "b")
    with BagWriter(tmp_path / "c") as w, pytest.raises(ValueError, match="unknown message type"):
        w.add_topic("/x", "nope_msgs/msg/Nope")


def test_write_error_marks_failed_without_raising(tmp_path):
    w = BagWriter(tmp_path / "b")
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    assert w.write("/clock", 1, _clock_bytes(1))

    def broken(*_a, **_k):
        raise OSError(28, "No space left on device")

    w._writer.add_message = broken
    assert w.write("/clock", 2, _clock_bytes(2)) is False
    assert w.failed and "No space" in w.error
    assert w.write("/clock", 3, _clock_bytes(3)) is False   # dropped, still no exception
    w.close()


def test_sigkill_loses_at_most_one_second_and_recover_salvages(tmp_path):
    """A child writes 5 topics at 1 kHz of sim time (paced at ~2x real time), reporting what it wrote;
    it is SIGKILLed mid-run. The recovered bag must hold every message older than 1 s before the last
    reported one."""
    bag = tmp_path / "killed"
    child = textwrap.dedent(f"""
        import sys, time
        from ehm.bag import BagWriter, typestore
        ts = typestore()
        Clock, Time = ts.types["rosgraph_msgs/msg/Clock"], ts.types["builtin_interfaces/msg/Time"]
        w = BagWriter(sys.argv[1])
        topics = {TOPICS!r}
        for t in topics:
            w.add_topic(t, "rosgraph_msgs/msg/Clock")
        k = 0
        t0 = time.monotonic()
        while True:
            ns = k * 1_000_000
            data = bytes(ts.serialize_cdr(Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)),
                                          "rosgraph_msgs/msg/Clock"))
            for t in topics:
                w.write(t, ns, data)
            if k % 100 == 0:
                print(ns, flush=True)
            k += 1
            while time.monotonic() - t0 < k / {2 * RATE_HZ}:
                time.sleep(0.0002)
    """)
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    p = subprocess.Popen([sys.executable, "-c", child, str(bag)], stdout=subprocess.PIPE, text=True, env=env)
    last = 0
    deadline = time.monotonic() + 60
    try:
        while last < 2_500_000_000 and time.monotonic() < deadline:
            line = p.stdout.readline()
            if not line:
                break
            last = int(line)
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.wait()
    assert last >= 2_500_000_000, "child did not write long enough"
    out = tmp_path / "recovered"
    counts = recover(bag, out)
    newest = max(t for _, _, t, _ in read_messages(out))
    assert set(counts) == set(TOPICS)
    assert newest >= last - 1_000_000_000, f"lost {(last - newest) / 1e9:.3f} s of data"
    # and nothing recovered is damaged: every message decodes and counts are consistent per topic
    n = {t: 0 for t in TOPICS}
    for topic, _, t, msg in read_messages(out):
        n[topic] += 1
        assert msg.clock.sec * 10**9 + msg.clock.nanosec == t
    assert n == counts


# --- what a bag holds: constants, schemas, hashes, QoS, metadata records (issue 20) -----------------------
EHM_TYPES = [f"ehm_msgs/msg/{n}" for n in ("CylinderTrajectory", "ValveCommand", "HydraulicState",
                                           "ControllerState", "CylinderStateBatch")]
STANDARD_TYPES = ["sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock", "geometry_msgs/msg/PoseStamped",
                  "geometry_msgs/msg/TwistStamped", "std_msgs/msg/Bool"]


def _write_all_types(path):
    with BagWriter(path, custom_data={"k": "v"}) as w:
        for i, t in enumerate(EHM_TYPES + STANDARD_TYPES):
            w.add_topic(f"/t{i}", t, [qos_profile(reliability="best_effort" if i % 2 else "reliable")])
        w.add_attachment("a.yaml", b"x: 1\n", "application/yaml")
        w.add_metadata("ehm", {"run": "r1"})
    return path


def _mcap_schemas(bag) -> dict[str, tuple[str, str]]:
    from mcap.reader import make_reader

    with open(bag / f"{bag.name}_0.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    return {s.name: (s.encoding, s.data.decode()) for s in summary.schemas.values()}


def test_string_constants_read_identically_in_rclpy_rosbags_and_mcap(tmp_path):
    """Every constant of every ehm_msgs type: the rclpy class attribute, rosbags (types registered from the
    bag's own schema, as AnyReader does) and the mcap ROS 2 reader (its parser on the bag's schema) agree."""
    import importlib

    from mcap_ros2._dynamic import _for_each_msgdef
    from rosbags.highlevel import AnyReader

    bag = _write_all_types(tmp_path / "b")
    schemas = _mcap_schemas(bag)
    seen = 0
    with AnyReader([bag]) as reader:
        for msgtype in EHM_TYPES:
            pkg, _, name = msgtype.split("/")
            rclpy_cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
            specs = {}
            _for_each_msgdef(msgtype, schemas[msgtype][1], lambda full, short, spec: specs.setdefault(full, spec))
            mcap_consts = {c.name: c.value for c in specs[msgtype].constants}
            rosbags_cls = reader.typestore.types[msgtype]
            rosbags_consts = {n: getattr(rosbags_cls, n) for n in dir(rosbags_cls) if n.isupper()}
            rclpy_consts = {n: getattr(rclpy_cls, n) for n in dir(rclpy_cls) if n.isupper() and n != "SLOT_TYPES"}
            assert rclpy_consts == rosbags_consts == mcap_consts, msgtype
            seen += len(rclpy_consts)
    assert seen >= 2   # ValveCommand.MODE_SPOOL / MODE_FLOW at least
    from ehm_msgs.msg import ValveCommand

    assert (ValveCommand.MODE_SPOOL, ValveCommand.MODE_FLOW) == ("spool", "flow")


def test_schemas_are_the_installed_msg_files_with_their_comments(tmp_path):
    """Schema text = the installed .msg file, then each dependency's installed file after an 80-'=' line
    and 'MSG: pkg/Type' (rosbag2's LocalMessageDefinitionSource); comments and units survive."""
    from ehm.bag import SCHEMA_SEPARATOR, interface_file

    bag = _write_all_types(tmp_path / "b")
    schemas = _mcap_schemas(bag)
    for msgtype in EHM_TYPES + STANDARD_TYPES:
        encoding, text = schemas[msgtype]
        assert encoding == "ros2msg"
        sections = text.split("\n" + SCHEMA_SEPARATOR)
        assert sections[0] == interface_file(msgtype).read_text(), msgtype
        for sec in sections[1:]:
            head, body = sec.split("\n", 1)
            assert head.startswith("MSG: ")
            dep = head[5:].replace("/", "/msg/") if head[5:].count("/") == 1 else head[5:]
            assert body == interface_file(dep).read_text(), (msgtype, dep)
    assert "[m^3/s]" in schemas["ehm_msgs/msg/ValveCommand"][1]          # units
    assert "# [Pa]" in schemas["ehm_msgs/msg/HydraulicState"][1]
    assert "MSG: std_msgs/Header" in schemas["sensor_msgs/msg/JointState"][1]   # dependencies follow
    assert "MSG: builtin_interfaces/Time" in schemas["sensor_msgs/msg/JointState"][1]


def test_channels_carry_qos_and_type_hash_and_the_rosbag2_record_matches_metadata_yaml(tmp_path):
    import json

    import yaml
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    from ehm.bag import interface_file

    bag = _write_all_types(tmp_path / "b")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    by_topic = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in meta["topics_with_message_count"]}
    with open(bag / "b_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        records = list(reader.iter_metadata())
    for ch in summary.channels.values():
        msgtype = summary.schemas[ch.schema_id].name
        jazzy = [h["hash_string"] for h in json.loads(interface_file(msgtype, ".json").read_text())["type_hashes"]
                 if h["type_name"] == msgtype][0]
        assert ch.metadata["topic_type_hash"] == jazzy == typestore().hash_rihs01(msgtype) == \
            by_topic[ch.topic]["type_description_hash"]
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == by_topic[ch.topic]["offered_qos_profiles"]
    rosbag2 = [m for m in records if m.name == "rosbag2"]
    assert len(rosbag2) == 2                                   # at open and at close, as Jazzy writes it
    assert all(m.metadata["ROS_DISTRO"] == "jazzy" for m in rosbag2)
    assert yaml.safe_load(rosbag2[-1].metadata["serialized_metadata"]) == meta
    assert meta["version"] == 9 and meta["ros_distro"] == "jazzy" and meta["custom_data"] == {"k": "v"}
    assert {m.name: dict(m.metadata) for m in records}["ehm"] == {"run": "r1"}
    # rosbags reads the QoS and checks every type hash against the schema it parsed
    with AnyReader([bag]) as r:
        rel = {c.topic: c.ext.offered_qos_profiles[0].reliability.name for c in r.connections}
    assert rel["/t0"] == "RELIABLE" and rel["/t1"] == "BEST_EFFORT"


def test_infinite_qos_durations_are_jazzys(tmp_path):
    """Infinite = rmw's RMW_DURATION_INFINITE (INT64_MAX ns = 9223372036 s + 854775807 ns), as Jazzy's
    rosbag2 records it, never Foxy's Fast DDS 2147483647 / 4294967295."""
    from ehm.bag import DURATION_INFINITE_NS, duration

    assert duration(DURATION_INFINITE_NS) == {"sec": 9223372036, "nsec": 854775807}
    assert duration(1_500_000_001) == {"sec": 1, "nsec": 500_000_001}
    with pytest.raises(ValueError):
        duration(-1)
    bag = _write_all_types(tmp_path / "b")
    text = (bag / "metadata.yaml").read_text()
    assert "9223372036" in text and "854775807" in text
    assert "2147483647" not in text and "4294967295" not in text


def test_recover_keeps_attachments_metadata_qos_and_hashes(tmp_path):
    """A bag cut in the middle of its data (as a killed recorder leaves it) recovers with its run record
    attachment, metadata records, custom_data and each channel's QoS and type hash."""
    import yaml

    from ehm.bag import read_attachments, read_metadata_records

    src = tmp_path / "src"
    with BagWriter(src, custom_data={"ehm.run": "C1"}) as w:
        w.add_attachment("ehm/run_record.yaml", b"run: C1\n", "application/yaml")
        w.add_metadata("ehm", {"run": "C1"})
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [qos_profile(reliability="best_effort", depth=0,
                                                                       history="unknown")])
        for k in range(3000):
            w.write("/clock", k * 10**6, _clock_bytes(k * 10**6))
    f = src / "src_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])           # torn: no summary, no closing records
    counts = recover(src, tmp_path / "out")
    assert 0 < counts["/clock"] < 3000
    out = tmp_path / "out"
    assert read_attachments(out) == {"ehm/run_record.yaml": b"run: C1\n"}
    recs = read_metadata_records(out)
    assert recs["ehm"] == {"run": "C1"} and recs["rosbag2"]["ROS_DISTRO"] == "jazzy"
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"] == {"ehm.run": "C1"}
    tm = meta["topics_with_message_count"][0]["topic_metadata"]
    assert tm["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert tm["offered_qos_profiles"][0]["history"] == "unknown"
    assert tm["type_description_hash"] == typestore().hash_rihs01("rosgraph_msgs/msg/Clock")
    assert len(list(read_messages(out))) == counts["/clock"]
