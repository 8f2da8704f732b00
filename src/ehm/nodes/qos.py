"""QoS of the ehm topics, and the publishers/subscriptions of the control topics (reliable or best
effort as the graph chooses, with message-loss injection where configured)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ehm.nodes.cdr import stamp_ns
from ehm.nodes.faults import LossyPublisher
from ehm.nodes.topics import CONTROL_TOPICS, to_default_namespace

#: History depth of the ehm topics' publishers and subscriptions (messages).
QOS_DEPTH = 10000
#: History depth of a real-time node's input subscriptions: the newest sample only (no backlog).
NEWEST = 1


def qos(depth: int = QOS_DEPTH, best_effort: bool = False) -> QoSProfile:
    """Keep-last QoS used on the ehm topics (reliable by default). Deep (10 s at 1 kHz) so that a subscriber
    lagging behind (the recorder on a loaded machine, or during a run advancing without its controller)
    loses nothing, while a writer never blocks: the control loop is never slowed by a slow reader."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE)


def latched_qos() -> QoSProfile:
    """QoS of the e-stop (/ehm/estop): reliable, transient local, the last value only — a node that joins
    late (started or restarted while the e-stop is engaged) receives the state in force at once. Its
    publishers must offer transient local too (a volatile publisher does not match these subscriptions)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def control_publisher(node, msgtype, topic: str, options):
    """Publisher of a control topic with the graph's QoS choice and, if configured, message loss."""
    pub = node.create_publisher(msgtype, topic, qos(best_effort=options.best_effort))
    if options.drop_fraction > 0.0:
        seed = options.drop_seed * 1000 + CONTROL_TOPICS.index(to_default_namespace(topic, node.get_namespace()))
        return LossyPublisher(pub, options.drop_fraction, seed)
    return pub


def control_subscription(node, msgtype, topic: str, callback, options, newest: bool = False):
    """Subscription of a control topic (best effort when the graph uses it; compatible with reliable).
    ``newest``: keep only the newest sample (real time: a subscriber that fell behind takes the latest
    state, not a backlog of old ones; measured on 2 cores: state → command p99 39 ms with the deep queue,
    4.1 ms with depth 1)."""
    return node.create_subscription(msgtype, topic, callback,
                                    qos(NEWEST if newest else QOS_DEPTH, best_effort=options.best_effort))


def decimated_subscription(node, msgtype, topic: str, callback, options, accept, newest: bool = False):
    """A control-topic subscription that deserialises only the messages whose header stamp [ns] passes
    ``accept(stamp_ns)`` and hands those to ``callback(msg)``.

    The others cost a raw-bytes callback and a 12-byte stamp read instead of a full Python message (the
    rig's command node reads the planner-tick states at its own, slower ticks in lockstep). A payload too short to hold a stamp is handed to ``callback`` as well (its
    deserialisation error surfaces there, as for an ordinary subscription)."""
    from rclpy.serialization import deserialize_message

    def raw(data: bytes):
        ns = stamp_ns(data)
        if ns is None or accept(ns):
            callback(deserialize_message(data, msgtype))

    return node.create_subscription(msgtype, topic, raw, qos(NEWEST if newest else QOS_DEPTH,
                                                             best_effort=options.best_effort), raw=True)
