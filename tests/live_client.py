"""A minimal Foxglove WebSocket protocol client for the live-view tests (the ``websockets`` package). It
offers the subprotocol ``foxglove.sdk.v1`` — foxglove-sdk's name for the ``foxglove.websocket.v1``
protocol (same messages; the SDK's server refuses a client that offers only the old name, HTTP 400) —
and the old name after it: reads the server's advertisements, subscribes to channels and decodes their
messages with the schema the server advertised — ``cdr``/``ros2msg`` with mcap_ros2's dynamic decoder,
``protobuf`` with the advertised FileDescriptorSet, ``json`` as JSON.
"""

from __future__ import annotations

import base64
import json
import struct
import time

from websockets.exceptions import ConnectionClosed

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
OP_MESSAGE_DATA = 0x01
OP_TIME = 0x02


def protobuf_decoder(schema_name: str, descriptor_set: bytes):
    """bytes -> protobuf message of ``schema_name`` from a serialised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
    return cls.FromString


class FoxgloveClient:
    def __init__(self, url: str, timeout: float = 10.0, subprotocols=SUBPROTOCOLS):
        from websockets.sync.client import connect

        self.ws = connect(url, subprotocols=list(subprotocols), open_timeout=timeout, max_size=None, compression=None,
                          proxy=None, legacy=True)   # loopback: never through a proxy of the environment
        self.subprotocol = self.ws.subprotocol
        self.server_info = None
        self.channels: dict[int, dict] = {}     # channel id -> advertisement
        self.by_topic: dict[str, dict] = {}
        self._subs: dict[int, int] = {}         # subscription id -> channel id
        self._decoders: dict[int, object] = {}
        self.time_ns = None
        self.closed = False                     # the server closed the connection
        self.messages: dict[str, list] = {}     # topic -> [(log_time ns, decoded)]
        self.received_at: dict[str, list] = {}  # topic -> [time.monotonic() at receipt]

    def close(self):
        self.ws.close()

    def _handle_text(self, text: str):
        msg = json.loads(text)
        op = msg.get("op")
        if op == "serverInfo":
            self.server_info = msg
        elif op == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch
                self.by_topic[ch["topic"]] = ch
        elif op == "unadvertise":
            for cid in msg["channelIds"]:
                ch = self.channels.pop(cid, None)
                if ch is not None:
                    self.by_topic.pop(ch["topic"], None)

    def _decoder(self, ch: dict):
        enc = ch["encoding"]
        if enc == "cdr":
            from mcap_ros2._dynamic import generate_dynamic

            return generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
        if enc == "protobuf":
            return protobuf_decoder(ch["schemaName"], base64.b64decode(ch["schema"]))
        if enc == "json":
            return lambda b: json.loads(b)
        raise ValueError(f"no decoder for encoding {enc!r}")

    def _handle_binary(self, data: bytes):
        op = data[0]
        if op == OP_MESSAGE_DATA:
            sub, t = struct.unpack_from("<IQ", data, 1)
            cid = self._subs.get(sub)
            if cid is None:
                return
            topic = self.channels[cid]["topic"] if cid in self.channels else str(cid)
            self.messages.setdefault(topic, []).append((t, self._decoders[sub](bytes(data[13:]))))
            self.received_at.setdefault(topic, []).append(time.monotonic())
        elif op == OP_TIME:
            (self.time_ns,) = struct.unpack_from("<Q", data, 1)

    def pump(self, seconds: float):
        """Read whatever arrives for this long."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            try:
                m = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            except ConnectionClosed:
                self.closed = True
                return
            if isinstance(m, str):
                self._handle_text(m)
            else:
                self._handle_binary(m)

    def wall_span(self, topic: str) -> float:
        """Seconds between the first and the last message of ``topic`` as this client received them."""
        ts = self.received_at.get(topic, [])
        return ts[-1] - ts[0] if len(ts) > 1 else 0.0

    def wait_for_topics(self, topics, timeout: float) -> set:
        """Read until every topic is advertised (returns the missing ones at the timeout)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            missing = set(topics) - set(self.by_topic)
            if not missing:
                return set()
            self.pump(0.2)
        return set(topics) - set(self.by_topic)

    def subscribe(self, topics):
        subs = []
        for topic in topics:
            ch = self.by_topic[topic]
            sid = len(self._subs) + 1
            self._subs[sid] = ch["id"]
            self._decoders[sid] = self._decoder(ch)
            subs.append({"id": sid, "channelId": ch["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def wait_for_messages(self, topics, count: int, timeout: float) -> dict:
        """Read until each topic has ``count`` messages; returns {topic: number received}."""
        end = time.monotonic() + timeout
        while time.monotonic() < end and any(len(self.messages.get(t, [])) < count for t in topics):
            self.pump(0.2)
        return {t: len(self.messages.get(t, [])) for t in topics}
