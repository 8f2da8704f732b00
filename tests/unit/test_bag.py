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

from ehm.bag import BagWriter, read_messages, recover, typestore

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
