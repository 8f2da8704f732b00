"""Recorder node: subscribes to the ehm topics and /clock as raw CDR bytes and writes a rosbag2 directory
(metadata.yaml + MCAP, Jazzy typestore, ehm_msgs registered) with :class:`ehm.bag.BagWriter`.

Parameters (ros__parameters):
  output (str, required)        bag directory to create
  topics (str[])                topics to record (default: every topic of docs/design.md and /clock), named as
                                in the default namespace /ehm: the recorder records them in its own namespace
                                (``__ns:=/m1``: /m1/cylinder_states, ..., /m1/clock) and stores that namespace
                                in the bag (custom_data ``ehm.namespace``; :func:`ehm.bag.read_messages`
                                gives the default names back)
  chunk_size (int, 16384)       MCAP chunk size [bytes]; at most one chunk is lost if the node is killed
  compression (str, "zstd")     "zstd" | "none"
  executor (str, "single")      rclpy executor: "single" or "events" (scripts/run.py passes its --executor)
  run ({name, scenario})        the run this bag records (scripts/run.py passes it): stored in the bag as
                                its run record (ehm.runrecord: scenario, resolved parameters, software)

A topic enters the bag when the recorder first sees a publisher of it (checked every
``DISCOVERY_PERIOD`` and on its first message), as ``ros2 bag record`` does: its channel then records
what the live graph reports for the topic's publishers (``get_publishers_info_by_topic``) — their
offered QoS profiles and the type hash of their type. Fast DDS does not announce a writer's history over
discovery, so history is ``unknown`` and depth 0 there, exactly as Jazzy's rosbag2 records it; the
reliability, durability, deadline, lifespan and liveliness are the publishers' own. A topic that never
had a publisher is left out.

Message log times are the messages' own header stamps (sim time in lockstep runs), so a bag of a
lockstep run is reproducible; messages without a header (std_msgs/Bool) get the node clock's time.
The recorder is outside the lockstep chain: if it fails (disk full, killed) the control loop goes on;
a write error is logged once and further messages are dropped.

Run as its own process (``run_node``), the recorder does not wake for each message: it takes whatever its
subscriptions hold every ``poll_period`` seconds (default 10 ms; the 10 s keep-last history on the ehm
topics covers any lag). At 1 kHz control a run produces 5–6 messages per tick; with the per-message
wake-ups of an executor-driven recorder the lockstep graph ran about 20 % slower (case 1: 1.7× instead of
2.1× real time when this was introduced, scripts/bench_graph.py). Spun by an executor (the in-process
graph) it uses ordinary callbacks; ``executor`` then names the executor kind of its own process when
``poll_period`` is 0.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

from rclpy.node import Node

from ehm import runrecord
from ehm.bag import DEFAULT_CHUNK_SIZE, NAMESPACE_KEY, BagWriter, qos_profile, type_hash
from ehm.config import ConfigError
from ehm.nodes.common import TOPIC_TYPES, TOPICS, load_config, message_class, node_kwargs, qos, run_node, stamp_ns
from ehm.nodes.topics import node_topic

#: Types whose CDR payload starts with a builtin_interfaces/Time (a Header's stamp or Clock.clock).
_STAMP_FIRST = {t for t in TOPIC_TYPES.values() if t != "std_msgs/msg/Bool"}
#: How often [s] the recorder looks for publishers of topics that are not in the bag yet.
DISCOVERY_PERIOD = 0.25
#: Period [s wall] of the recorder's health status on /diagnostics.
DIAGNOSTICS_PERIOD = 1.0


def offered_qos(profile) -> dict:
    """An rclpy QoSProfile (as the graph reports a publisher's) as an ``offered_qos_profiles`` entry:
    policy names as rmw spells them, durations in ns as reported (infinite = INT64_MAX ns)."""
    return qos_profile(history=profile.history.name.lower(), depth=profile.depth,
                       reliability=profile.reliability.name.lower(), durability=profile.durability.name.lower(),
                       deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
                       liveliness=profile.liveliness.name.lower(),
                       liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
                       avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


@dataclass(frozen=True)
class RecorderParams:
    output: str
    topics: tuple[str, ...] = tuple(TOPIC_TYPES)
    chunk_size: int = DEFAULT_CHUNK_SIZE
    compression: str = "zstd"
    queue_depth: int = 10000
    best_effort: bool = False     # subscribe best effort (needed when the graph publishes best effort)
    executor: str = "single"
    poll_period: float = 0.01     # [s] between batch takes when run as its own process (0: callbacks)
    run: dict[str, Any] = field(default_factory=dict)   # {name, scenario}: the run record's source

    def validate(self):
        if not (self.poll_period >= 0.0 and self.poll_period <= 1.0):
            raise ValueError(f"poll_period must be in [0, 1] s, got {self.poll_period}")
        if self.executor not in ("single", "events"):
            raise ValueError(f"executor must be 'single' or 'events', got {self.executor!r}")
        unknown = [t for t in self.topics if t not in TOPIC_TYPES]
        if unknown:
            raise ValueError(f"topics: unknown topic(s) {unknown}; known: {sorted(TOPIC_TYPES)}")
        if self.chunk_size < 1024:
            raise ValueError(f"chunk_size must be >= 1024 bytes, got {self.chunk_size}")
        if self.run and (set(self.run) - {"name", "scenario"} or not isinstance(self.run.get("scenario"), dict)):
            raise ValueError("run must be {name: <run name>, scenario: <scenario mapping>}")


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder", **node_kwargs(**kwargs))
        self.params = load_config(self, RecorderParams)
        self.executor_kind = self.params.executor
        self.poll_period = self.params.poll_period
        record = self._run_record(self.params.run)
        #: (fully qualified name in this node's namespace, type) of every recorded topic
        self.topics = [(node_topic(self, t), TOPIC_TYPES[t]) for t in self.params.topics]
        self.writer = BagWriter(self.params.output, chunk_size=self.params.chunk_size,
                                compression=self.params.compression,
                                custom_data={**(runrecord.custom_data(record) if record else {}),
                                             NAMESPACE_KEY: self.get_namespace()})
        if record is not None:
            self.writer.add_attachment(runrecord.ATTACHMENT, runrecord.dump(record), runrecord.MEDIA_TYPE)
            self.writer.add_metadata(runrecord.METADATA_RECORD, runrecord.summary(record))
        self._reported_failure = False
        self._subs = []   # (subscription, callback) per topic
        for topic, msgtype in self.topics:
            cb = self._callback(topic, msgtype)
            sub = self.create_subscription(message_class(msgtype), topic, cb,
                                           qos(self.params.queue_depth, best_effort=self.params.best_effort),
                                           raw=True)
            self._subs.append((sub, cb))
        self._last_discovery = 0.0
        from diagnostic_msgs.msg import DiagnosticArray

        self._diag_pub = self.create_publisher(DiagnosticArray, TOPICS["diagnostics"], qos(10))
        self._next_diag = 0.0
        if not self.poll_period:   # spun by an executor: discovery on a timer (run_node's loop polls)
            self._discovery_timer = self.create_timer(DISCOVERY_PERIOD, self.discover)
        # health status: on this timer where an executor spins the node (in-process graphs), from poll()
        # in the recorder's own process (no executor there)
        self.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics)
        self.discover()
        self.get_logger().info(f"recording {len(self.params.topics)} topics to {self.params.output}"
                               + (f" (run record of '{record['run']}')" if record else " (no run record)"))

    def _run_record(self, run: dict):
        if not run:
            return None
        try:
            return runrecord.run_record(str(run.get("name", "")), run["scenario"])
        except (ConfigError, OSError, ValueError) as exc:   # the bag is still worth recording
            self.get_logger().error(f"cannot build the run record ({exc}); recording without it")
            return None

    def _declare(self, topic: str, msgtype: str, infos=None) -> None:
        """Put ``topic`` into the bag with what the graph reports for its publishers now."""
        infos = self.get_publishers_info_by_topic(topic) if infos is None else infos
        if not infos:
            self.get_logger().warning(f"{topic}: no publisher in the graph at its first message; "
                                      "recording it without offered QoS profiles")
        digest = type_hash(msgtype)
        offered = {str(i.topic_type_hash) for i in infos if str(i.topic_type_hash).startswith("RIHS01_")}
        if offered and digest not in offered:
            digest = sorted(offered)[0]
            self.get_logger().error(f"{topic}: publishers offer type hash(es) {sorted(offered)}, the installed "
                                    f"{msgtype} has {type_hash(msgtype)}; recording the publishers' (readers will "
                                    "see that the bag's schema does not match its data)")
        self.writer.add_topic(topic, msgtype, [offered_qos(i.qos_profile) for i in infos], digest)

    def discover(self) -> int:
        """Declare every subscribed topic that now has a publisher (returns how many were added)."""
        self._last_discovery = time.monotonic()
        n = 0
        for topic, msgtype in self.topics:
            if self.writer.has_topic(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if infos:
                self._declare(topic, msgtype, infos)
                n += 1
        return n

    def _callback(self, topic: str, msgtype: str):
        from_payload = msgtype in _STAMP_FIRST

        def cb(data: bytes):
            t = stamp_ns(data) if from_payload else None
            if t is None:
                t = self.get_clock().now().nanoseconds
            if not self.writer.has_topic(topic):
                self._declare(topic, msgtype)
            if not self.writer.write(topic, t, data) and not self._reported_failure:
                self._reported_failure = True
                self.get_logger().error(f"bag writer failed ({self.writer.error}); dropping messages, "
                                        "control is not affected")
        return cb

    def poll(self) -> int:
        """Take and write every message waiting in the subscriptions (the polling loop of ``run_node``);
        returns how many. Messages are written topic by topic; the bag's reader orders them by time."""
        now = time.monotonic()
        if now - self._last_discovery > DISCOVERY_PERIOD:
            self.discover()
        if now >= self._next_diag:
            self.publish_diagnostics()
        n = 0
        for sub, cb in self._subs:
            handle = sub.handle
            with handle:
                while True:
                    taken = handle.take_message(sub.msg_type, True)
                    if taken is None:
                        break
                    cb(taken[0])
                    n += 1
        return n

    def publish_diagnostics(self) -> None:
        """Recorder health on /diagnostics: OK while the bag is written, ERROR once the writer failed
        (messages dropped; control is not affected); messages written, topics in the bag."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        self._next_diag = time.monotonic() + DIAGNOSTICS_PERIOD
        w = self.writer
        level = DiagnosticStatus.ERROR if w.failed else DiagnosticStatus.OK
        values = {"messages": str(w.message_count), "topics": str(sum(w.has_topic(t) for t, _ in self.topics)),
                  "output": str(self.params.output), "writer_error": str(w.error or "")}
        status = DiagnosticStatus(level=level, name=f"ehm/recorder: {self.get_fully_qualified_name()}",
                                  message=f"writer failed: {w.error}" if w.failed else "recording",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)

    def close(self):
        try:
            self.discover()   # publishers that appeared since the last look, even without a message
        except Exception as exc:  # noqa: BLE001 - the graph may be going down; the bag matters more
            self.get_logger().warning(f"last publisher discovery failed: {exc}")
        self.writer.close()
        self.get_logger().info(f"bag closed: {self.writer.message_count} messages"
                               + (f" (writer error: {self.writer.error})" if self.writer.failed else ""))


def main(argv=None) -> int:
    return run_node(RecorderNode, argv)


if __name__ == "__main__":
    sys.exit(main())
