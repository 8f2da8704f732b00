"""The live view's bridge: an rclpy node that serves the ehm graph over the Foxglove WebSocket protocol
(foxglove-sdk's server, protocol ``foxglove.websocket.v1``).

Channels it advertises:

- every ehm topic (:data:`ehm.nodes.common.TOPIC_TYPES` and the state extensions), forwarded as it is on
  the wire: encoding ``cdr``, schema ``pkg/msg/Type`` in ``ros2msg`` (the installed ``.msg`` text with
  its dependencies, as in the bags: :func:`ehm.bag.message_definition`). A topic faster than
  ``topic_rate`` is forwarded at that rate (its latest message; nothing queues up behind a slow client);
- ``/ehm/live/tracking`` (JSON, :data:`ehm.live.model.TRACKING_SCHEMA`): the values of the plots
  (:class:`ehm.live.model.LiveModel`) at ``tracking_rate``;
- for the arm, ``/ehm/live/scene`` (``foxglove.SceneUpdate``) and ``/ehm/live/tf``
  (``foxglove.FrameTransforms``) at ``scene_rate`` (:class:`ehm.live.scene.ArmScene`).

Log times are the messages' header stamps (the graph's time: sim time in lockstep, wall time in
real-time mode); the server broadcasts the latest as its time. The subscriptions are best effort with a
short queue and taken in batches (a polling node, like the recorder): the bridge never slows the graph.
Rates are wall-clock rates (what a person can see); the server listens on ``host`` (loopback by default).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Optional

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from ehm.live.model import SCENE_TOPIC, TF_TOPIC, TRACKING_SCHEMA, TRACKING_TOPIC, LiveModel
from ehm.live.scene import DEFAULT_ARM, default_scene, scene_from_scenario  # noqa: F401 (re-exported)
from ehm.nodes.cdr import stamp_ns
from ehm.nodes.topics import EXTENSION_TYPES, TOOL_READS, TOPIC_TYPES, TOPICS, message_class

#: Every ehm topic the bridge forwards (TOOL_READS["live_bridge"]: the recorded ones but /clock, and the
#: state extensions; the runner counts these reads in a lockstep graph's start conditions).
LIVE_TOPIC_TYPES = {TOPICS[k]: {**TOPIC_TYPES, **EXTENSION_TYPES}[TOPICS[k]] for k in TOOL_READS["live_bridge"]}
_UNSTAMPED = {"std_msgs/msg/Bool"}


@dataclass(frozen=True)
class LiveParams:
    """Section ``live`` of ``config/foxglove/live.yaml``.

    host: address the WebSocket server binds to (127.0.0.1: this machine only). port: its TCP port (0:
    any free one). topic_rate [Hz]: most messages per second forwarded per ehm topic. tracking_rate,
    scene_rate [Hz]: rates of the derived channels. poll_period [s]: how often the subscriptions are
    taken. queue_depth: messages a subscription keeps between takes. message_backlog: messages the server
    buffers per client (the oldest is dropped when a client reads too slowly).
    """

    host: str = "127.0.0.1"
    port: int = 8765
    topic_rate: float = 50.0
    tracking_rate: float = 50.0
    scene_rate: float = 20.0
    poll_period: float = 0.01
    queue_depth: int = 100
    message_backlog: int = 1024

    def validate(self) -> None:
        if not 0 <= int(self.port) <= 65535:
            raise ValueError(f"port must be in [0, 65535], got {self.port}")
        for k in ("topic_rate", "tracking_rate", "scene_rate", "poll_period"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be finite and > 0, got {v}")
        if self.queue_depth < 1 or self.message_backlog < 1:
            raise ValueError("queue_depth and message_backlog must be >= 1")

    def __post_init__(self):
        self.validate()


class _Throttle:
    """At most one event per ``period`` [s] of the monotonic clock."""

    def __init__(self, rate: float):
        self.period = 1.0 / float(rate)
        self.next = 0.0

    def ready(self, now: float) -> bool:
        if now < self.next:
            return False
        self.next = max(self.next + self.period, now)
        return True


class LiveBridge(Node):
    """The bridge node. ``scene_for(names)`` returns the :class:`~ehm.live.scene.ArmScene` for the cylinder
    names the graph publishes (or None: no scene), called once at the first state. ``graph_namespace``: the
    namespace of the graph to show (default /ehm); its topics are served under their default names (the
    layout's), whatever the namespace."""

    def __init__(self, params: LiveParams, scene_for: Optional[Callable] = None, graph_namespace: str = "/ehm",
                 **kwargs):
        super().__init__("live_bridge", **kwargs)
        from ehm.nodes.topics import in_namespace
        import foxglove
        from foxglove import Capability, Channel, Context, Schema

        from ehm.bag import message_definition

        self.params = params
        self.poll_period = params.poll_period
        self.model = LiveModel()
        self._scene_for = scene_for
        self.scene = None
        self._scene_checked = False
        self.fg_context = Context()
        self.server = foxglove.start_server(name="ehm live", host=params.host, port=int(params.port),
                                            capabilities=[Capability.Time], supported_encodings=["json", "cdr"],
                                            context=self.fg_context, message_backlog_size=int(params.message_backlog))
        self.port = self.server.port
        self.channels = {}
        self._subs = []
        q = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(params.queue_depth),
                       reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, msgtype in LIVE_TOPIC_TYPES.items():
            enc, text = message_definition(msgtype)
            self.channels[topic] = Channel(topic, message_encoding="cdr", context=self.fg_context,
                                           schema=Schema(name=msgtype, encoding=enc, data=text.encode()))
            sub = self.create_subscription(message_class(msgtype), in_namespace(topic, graph_namespace),
                                           lambda _m: None, q, raw=True)
            self._subs.append((topic, msgtype, sub))
        self.tracking_channel = Channel(TRACKING_TOPIC, schema=TRACKING_SCHEMA, context=self.fg_context)
        self.scene_channel = self.tf_channel = None
        self._throttle = {t: _Throttle(params.topic_rate) for t in LIVE_TOPIC_TYPES}
        self._pending: dict[str, tuple[int, bytes]] = {}
        self._tracking_throttle = _Throttle(params.tracking_rate)
        self._scene_throttle = _Throttle(params.scene_rate)
        self.graph_ns: Optional[int] = None
        self.forwarded = 0
        self.received = 0
        self.get_logger().info(f"Foxglove WebSocket server on ws://{params.host}:{self.port} "
                               f"({len(self.channels)} ehm topics)")

    # ---------------------------------------------------------------------------------- inputs
    def _decode_safely(self, topic: str, msgtype: str, data: bytes) -> None:
        try:
            self._decode(topic, msgtype, data, stamp_ns(data) or 0)
        except Exception as exc:  # noqa: BLE001 - a bad message must not stop the view
            self.get_logger().warning(f"{topic}: cannot decode a message ({exc})", throttle_duration_sec=5.0)

    def _decode(self, topic: str, msgtype: str, data: bytes, t: int) -> None:
        m = deserialize_message(data, message_class(msgtype))
        if topic == TOPICS["cylinder_states"]:
            self.model.on_state(t, m.name, m.position, m.velocity)
        elif topic == TOPICS["planned"]:
            self.model.on_planned(t, m.name, m.position, m.velocity, m.acceleration)
        elif topic == TOPICS["controller_state"]:
            self.model.on_controller(m.position_error, m.command, m.saturated)
        elif topic == TOPICS["valve_commands"]:
            self.model.on_command(m.command)
        elif topic == TOPICS["hydraulics"]:
            self.model.on_hydraulics(m.head_pressure, m.rod_pressure, m.supply_pressure, m.pump_flow,
                                     m.load_sensing_pressure, m.tipping_moment)
        elif topic == TOPICS["ee_desired"]:
            self.model.on_desired_tool(m.pose.position.x, m.pose.position.z)

    #: Topics of which every message is decoded (the planner samples the tracking error pairs states with).
    _EVERY = {TOPICS["planned"]}
    _DECODED = {TOPICS[k] for k in ("cylinder_states", "planned", "controller_state", "valve_commands",
                                     "hydraulics", "ee_desired")}

    def poll(self) -> int:
        """Take what the subscriptions hold, forward and derive (run_node's polling loop calls this)."""
        now = time.monotonic()
        n = 0
        for topic, msgtype, sub in self._subs:
            last = None
            every = topic in self._EVERY
            handle = sub.handle
            with handle:
                while True:
                    taken = handle.take_message(sub.msg_type, True)
                    if taken is None:
                        break
                    if every and last is not None:
                        self._decode_safely(topic, msgtype, last)
                    last = taken[0]
                    n += 1
            if last is None:
                continue
            t = None if msgtype in _UNSTAMPED else stamp_ns(last)
            if t is not None and (self.graph_ns is None or t > self.graph_ns):
                self.graph_ns = t
            t = t if t is not None else (self.graph_ns or time.time_ns())
            self._pending[topic] = (t, last)
            if topic in self._DECODED:
                self._decode_safely(topic, msgtype, last)
        self.received += n
        for topic in list(self._pending):
            if self._throttle[topic].ready(now):
                t, data = self._pending.pop(topic)
                self.channels[topic].log(data, log_time=int(t))
                self.forwarded += 1
        if self.graph_ns is not None and n:
            self.server.broadcast_time(int(self.graph_ns))
        self._derived(now)
        return n

    # --------------------------------------------------------------------------------- derived
    def _ensure_scene(self) -> None:
        if self._scene_checked or not self.model.names:
            return
        self._scene_checked = True
        if self._scene_for is None:
            return
        try:
            self.scene = self._scene_for(self.model.names)
        except Exception as exc:  # noqa: BLE001 - the topics are still worth serving
            self.get_logger().error(f"no 3D scene: {exc}")
            self.scene = None
        if self.scene is not None:
            from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

            self.scene_channel = SceneUpdateChannel(SCENE_TOPIC, context=self.fg_context)
            self.tf_channel = FrameTransformsChannel(TF_TOPIC, context=self.fg_context)
            self.get_logger().info(f"3D scene of the arm on {SCENE_TOPIC}, transforms on {TF_TOPIC}")

    def _derived(self, now: float) -> None:
        m = self.model
        if m.positions is None:
            return
        self._ensure_scene()
        if self.scene is not None and self._scene_throttle.ready(now):
            x = m.positions
            try:
                m.tipping = self.scene.tipping(x, m.tipping_moment)
                self.scene.offer_tool_poses(self.scene.tool_tip(x), m.desired_tool)
                if self.scene_channel.has_sinks():
                    self.scene_channel.log(self.scene.update(x, m.state_ns, m.tipping_moment), log_time=m.state_ns)
                if self.tf_channel.has_sinks():
                    self.tf_channel.log(self.scene.frame_transforms(x, m.state_ns), log_time=m.state_ns)
            except ValueError as exc:
                self.get_logger().warning(f"scene: {exc}", throttle_duration_sec=5.0)
        if self._tracking_throttle.ready(now):
            msg = m.tracking()
            if msg is not None:
                self.tracking_channel.log(msg, log_time=m.state_ns)

    def close(self) -> None:
        import resource

        ru = resource.getrusage(resource.RUSAGE_SELF)
        self.get_logger().info(f"live view closed: {self.received} messages received, {self.forwarded} forwarded, "
                               f"{ru.ru_utime + ru.ru_stime:.1f} s CPU")
        self.server.stop()
