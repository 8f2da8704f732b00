"""Recorder node: subscribes to the ehm topics and /clock as raw CDR bytes and writes a rosbag2 directory
(metadata.yaml + MCAP, Jazzy typestore, ehm_msgs registered) with :class:`ehm.bag.BagWriter`.

Parameters (ros__parameters):
  output (str, required)        bag directory to create
  topics (str[])                topics to record (default: every topic of DESIGN.md and /clock)
  chunk_size (int, 16384)       MCAP chunk size [bytes]; at most one chunk is lost if the node is killed
  compression (str, "zstd")     "zstd" | "none"
  executor (str, "single")      rclpy executor: "single" or "events" (scripts/run.py passes its --executor)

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
from dataclasses import dataclass

from rclpy.node import Node

from ehm.bag import DEFAULT_CHUNK_SIZE, BagWriter
from ehm.nodes.common import TOPIC_TYPES, load_config, message_class, node_kwargs, qos, run_node, stamp_ns

#: Types whose CDR payload starts with a builtin_interfaces/Time (a Header's stamp or Clock.clock).
_STAMP_FIRST = {t for t in TOPIC_TYPES.values() if t != "std_msgs/msg/Bool"}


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


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder", **node_kwargs(**kwargs))
        self.params = load_config(self, RecorderParams)
        self.executor_kind = self.params.executor
        self.poll_period = self.params.poll_period
        self.writer = BagWriter(self.params.output, chunk_size=self.params.chunk_size,
                                compression=self.params.compression)
        self._reported_failure = False
        self._subs = []   # (subscription, callback) per topic
        for topic in self.params.topics:
            msgtype = TOPIC_TYPES[topic]
            self.writer.add_topic(topic, msgtype)
            cb = self._callback(topic, msgtype)
            sub = self.create_subscription(message_class(msgtype), topic, cb,
                                           qos(self.params.queue_depth, best_effort=self.params.best_effort),
                                           raw=True)
            self._subs.append((sub, cb))
        self.get_logger().info(f"recording {len(self.params.topics)} topics to {self.params.output}")

    def _callback(self, topic: str, msgtype: str):
        from_payload = msgtype in _STAMP_FIRST

        def cb(data: bytes):
            t = stamp_ns(data) if from_payload else None
            if t is None:
                t = self.get_clock().now().nanoseconds
            if not self.writer.write(topic, t, data) and not self._reported_failure:
                self._reported_failure = True
                self.get_logger().error(f"bag writer failed ({self.writer.error}); dropping messages, "
                                        "control is not affected")
        return cb

    def poll(self) -> int:
        """Take and write every message waiting in the subscriptions (the polling loop of ``run_node``);
        returns how many. Messages are written topic by topic; the bag's reader orders them by time."""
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

    def close(self):
        self.writer.close()
        self.get_logger().info(f"bag closed: {self.writer.message_count} messages"
                               + (f" (writer error: {self.writer.error})" if self.writer.failed else ""))


def main(argv=None) -> int:
    return run_node(RecorderNode, argv)


if __name__ == "__main__":
    sys.exit(main())
