"""The one generic node adapter: runs a layer of the declared schedule (:mod:`ehm.sim.schedule`) inside an
rclpy node, with the topics of the port table (:mod:`ehm.nodes.wiring`).

A layer node subclasses :class:`LayerNode` with ``layer`` = its schedule key and implements ``act(k,
inputs)`` (lockstep: the inputs of tick k, complete or declared dead, see :class:`ehm.sim.ticking.LayerTicker`)
and, for real time, what it does with the latest values. The adapter builds the node's parameters, the
e-stop subscription, the input subscriptions (stamp → tick, converter, a rejected message logged and
counted in ``errors``), the ticker and its watchdog timer, and the publishers with the port's QoS.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Iterable

from rclpy.node import Node

from ehm.nodes.graph import node_setup
from ehm.nodes.params import node_config, node_kwargs
from ehm.nodes.process import stop_requested
from ehm.nodes.qos import (NEWEST, QOS_DEPTH, control_publisher, control_subscription, decimated_subscription,
                           latched_qos, qos)
from ehm.nodes.topics import TOPICS, in_namespace
from ehm.nodes.wiring import MESSAGES, QOS_CLASS
from ehm.realtime.throttle import Throttled
from ehm.sim.ticking import LayerTicker

#: Wall period [s] of the lockstep watchdog (declares overdue inputs dead after node.lockstep_timeout).
WATCH_PERIOD = 0.02
#: Poll period [s] of the lockstep start's wait for a node's publishers to match their readers.
MATCH_POLL = 0.002
#: Sentinel of a rejected message: the converter failed, nothing is filed.
REJECTED = object()


class LayerNode(Node):
    """Base of the layer nodes: parameters, e-stop, inputs by the schedule, publishers by the port table."""

    layer_name = ""

    def __init__(self, **kwargs):
        super().__init__(self.layer_name, **node_kwargs(**kwargs))
        self.setup = node_setup(node_config(self))
        from ehm.nodes.declared import declare_fixed, watchdog_parameters

        declare_fixed(self)     # the run's scenario.* / node.* parameters: read-only, described
        self._refuse_unknown_parameters()
        self.scenario = self.setup.scenario
        self.schedule = self.setup.schedule
        self.spec = self.schedule[self.layer_name]
        self.lockstep = self.setup.lockstep
        self.options = self.setup.options
        self.executor_kind = self.options.executor
        self.names = tuple(self.scenario.names)
        self.errors = 0
        from ehm.nodes.safety import NodeSafety

        self.safety = NodeSafety(self)   # latched e-stop, heartbeat, authority, /diagnostics
        self.live_parameters(*watchdog_parameters(self))
        self.ticker = LayerTicker(self.spec, self.setup.n_ticks, self.options.lockstep_timeout, self._first_act,
                                  self.on_dead) if self.lockstep else None
        self._port_publishers: dict[str, Any] = {}   # topic -> the rclpy publisher of a port
        #: realtime: the latest accepted value of every input
        self.latest: dict[str, Any] = {}
        self._reject_log = self.throttled("error", 1.0)

    def throttled(self, severity: str, period: float) -> Throttled:
        """A log call of this node that costs nothing while throttled (:class:`ehm.realtime.throttle.Throttled`;
        rclpy's own throttle inspects the caller's source file on every call: tens of ms at 1 kHz)."""
        return Throttled(self.get_logger(), severity, period)

    # -- ports ------------------------------------------------------------------------------------------
    def topic(self, port: str) -> str:
        """The fully qualified topic of ``port`` in this node's namespace (default /ehm)."""
        return in_namespace(TOPICS[port], self.get_namespace())

    def publisher(self, port: str):
        cls = QOS_CLASS.get(port)
        if cls == "control":
            pub = control_publisher(self, MESSAGES[port], self.topic(port), self.options)
        else:
            pub = self.create_publisher(MESSAGES[port], self.topic(port), self._qos(cls))
        # keyed by the default-namespace name, as node.wait_for lists it
        self._port_publishers[TOPICS[port]] = getattr(pub, "_pub", pub)
        return pub

    def unmatched_outputs(self) -> list[str]:
        """The ``node.wait_for`` conditions ("topic:count") on this node's own publishers that do not hold
        yet: fewer subscriptions *matched with that publisher* than counted. The graph may already list a
        subscription (discovery of its participant) before this publisher has matched it; a message
        published in between is lost for that reader (volatile durability) — a recorder's bag starts short."""
        out = []
        for w in self.options.wait_for:
            topic, _, count = w.rpartition(":")
            pub = self._port_publishers.get(topic)
            if pub is not None and pub.get_subscription_count() < int(count):
                out.append(w)
        return out

    def _first_act(self, k: int, inputs: dict) -> None:
        """Lockstep: before this node's first output, wait (bounded by ``node.startup_timeout``, polling
        every ``MATCH_POLL`` s) until its publishers have matched their readers (:meth:`unmatched_outputs`),
        then act; later ticks go straight to :meth:`act`."""
        t0 = time.monotonic()
        deadline = t0 + self.options.startup_timeout
        first = self.unmatched_outputs()
        while (missing := self.unmatched_outputs()) and time.monotonic() < deadline and not stop_requested():
            time.sleep(MATCH_POLL)
        if first and not missing:
            self.get_logger().info(f"publishers matched their readers {time.monotonic() - t0:.3f} s after "
                                   f"the first input ({first} were not yet)")
        if missing:
            self.get_logger().error(f"publishers not matched with their readers after "
                                    f"{self.options.startup_timeout} s: {missing}; going on")
        self.ticker.act = self.act
        self.act(k, inputs)

    def subscribe(self, port: str, callback: Callable, accept: Callable[[int], bool] | None = None,
                  newest: bool = False):
        """Subscribe ``callback(msg)`` to a port; with ``accept(stamp_ns)`` only those messages are
        deserialised (the others cost a raw callback); ``newest``: a history of one sample (the layers'
        inputs in real time, :data:`ehm.nodes.qos.NEWEST`)."""
        cls = QOS_CLASS.get(port)
        if accept is not None:
            return decimated_subscription(self, MESSAGES[port], self.topic(port), callback, self.options, accept,
                                          newest)
        if cls == "control":
            return control_subscription(self, MESSAGES[port], self.topic(port), callback, self.options, newest)
        return self.create_subscription(MESSAGES[port], self.topic(port), callback, self._qos(cls, newest))

    def _qos(self, cls, newest: bool = False):
        if cls == "latched":
            return latched_qos()
        depth = NEWEST if newest else QOS_DEPTH
        if cls == "fast":
            return qos(depth, best_effort=self.options.best_effort)
        return qos(10) if cls == "operator" else qos(depth)

    def input_topic(self, name: str) -> str:
        return self.topic(self.spec.input(name).topic_key(self.lockstep))

    def subscribe_input(self, name: str, convert: Callable | None = None, what: str = "",
                        on_value: Callable[[Any, Any], None] | None = None, decimate: bool = False) -> str:
        """Subscribe input ``name`` of the layer; returns its topic. ``convert(msg)`` raising ValueError
        rejects the message (logged "<what>: …", counted in ``errors``; see :meth:`_file`).
        Lockstep: filed by the tick of its stamp (``decimate``: only messages of ticks that need it are
        deserialised); real time: a newest-sample subscription, kept as the latest value and handed to
        ``on_value(value, msg)``."""
        spec = self.spec.input(name)
        port = spec.topic_key(self.lockstep)

        def callback(msg):
            value = msg
            if convert is not None:
                try:
                    value = convert(msg)
                except ValueError as exc:
                    self.errors += 1
                    self._reject_log(lambda: f"{what}: {exc}")
                    value = REJECTED
            if self.lockstep:
                self._file(name, self.schedule.tick_of(stamp_ns_of(msg)), value)
            elif value is not REJECTED:
                self.latest[name] = value
                if on_value is not None:
                    on_value(value, msg)

        accept = None
        if decimate and self.lockstep:
            accept = lambda ns: spec.needed_at(self.schedule.tick_of(ns))  # noqa: E731
        self.subscribe(port, callback, accept, newest=not self.lockstep)
        return self.topic(port)

    def _file(self, name: str, k: int, value) -> None:
        """Lockstep: file an input. A rejected value marks the tick only for inputs that may die (the tick
        then goes on with the fallback at once); a rejected value of an input that cannot die is filed as
        None (``act`` sees it and skips what needs it)."""
        if value is REJECTED:
            if self.reject_marks_tick(name):
                self.ticker.put(name, k, None)
            return
        self.ticker.put(name, k, value)

    def reject_marks_tick(self, name: str) -> bool:
        """Whether a rejected message of input ``name`` still marks its tick (filed as None) rather than
        leaving the tick to wait for a valid one or the timeout."""
        return True

    def live_parameters(self, defaults: dict, apply: Callable[[dict], str]) -> None:
        """Declare the node parameters ``defaults`` (name → default, or an :class:`ehm.nodes.declared.Live`
        with description, unit and range) as live inputs: their values at start and every later change go
        to ``apply(changes)`` (name → value), which returns a log line or raises ValueError; a refused
        change (out of its range, or refused by ``apply``) keeps the values in force and is answered with
        the error (logged, counted in ``errors``)."""
        from rcl_interfaces.msg import SetParametersResult

        from ehm.nodes.declared import Live, check_range, descriptor

        specs = {n: d if isinstance(d, Live) else Live(d, f"live parameter '{n}'") for n, d in defaults.items()}
        for name, spec in specs.items():
            if not self.has_parameter(name):
                self._declaring.add(name)
                self.declare_parameter(name, spec.default, descriptor(name, spec.default, spec))
                self._declaring.discard(name)
        apply({n: self.get_parameter(n).value for n in defaults})

        def on_set(params):
            changes = {p.name: p.value for p in params if p.name in defaults}
            if not changes:
                return SetParametersResult(successful=True)
            try:
                for name, value in changes.items():
                    check_range(name, value, specs[name])
                self.get_logger().info(apply(changes))
            except ValueError as exc:
                self.errors += 1
                self.get_logger().error(str(exc))
                return SetParametersResult(successful=False, reason=str(exc))
            return SetParametersResult(successful=True)

        self.add_on_set_parameters_callback(on_set)

    def _refuse_unknown_parameters(self) -> None:
        """A set of a parameter the node does not have is refused (the nodes allow undeclared parameters
        only to take their params file as it is)."""
        from rcl_interfaces.msg import SetParametersResult

        self._declaring: set[str] = set()    # names the node itself is declaring (live_parameters)

        def on_set(params):
            unknown = [p.name for p in params if not self.has_parameter(p.name) and p.name not in self._declaring]
            if unknown:
                return SetParametersResult(successful=False, reason=f"unknown parameter(s) {unknown}")
            return SetParametersResult(successful=True)

        self.add_on_set_parameters_callback(on_set)

    def start_watchdog(self) -> None:
        if self.lockstep:
            self.create_timer(WATCH_PERIOD, self.ticker.watch)

    # -- behaviour of the layer -------------------------------------------------------------------------
    def act(self, k: int, inputs: dict) -> None:  # pragma: no cover - every layer node overrides it
        raise NotImplementedError

    def on_dead(self, k: int, name: str) -> None:
        """Log that input ``name`` was declared dead on tick ``k``, with the spec's fallback."""
        src = {"setpoint": "command node", "plan": "planner", "command": "controller"}.get(name, "upstream node")
        self.get_logger().error(f"no {name} for tick {k} within {self.options.lockstep_timeout} s: {src} "
                                f"presumed dead, not waiting for it again until it is back "
                                f"({self.spec.input(name).fallback})", throttle_duration_sec=1.0)

    @property
    def estop(self) -> bool:
        """Whether the layer is stopped (its e-stop behaviour): the operator's e-stop, a lost heartbeat or a
        publisher without authority on an input (:class:`ehm.nodes.safety.NodeSafety`)."""
        return self.safety.stopped()

    def on_stop_change(self) -> None:
        """Called when the stop reasons change (a node that must act at once overrides it)."""

    def diagnostic_values(self) -> dict:
        """Node-specific key/values of its /diagnostics status."""
        return {}

    def stamp(self, k: int) -> int:
        """Stamp [ns] of what this node publishes for tick k: t_k in lockstep, the clock in real time."""
        return k * self.setup.period_ns if self.lockstep else self.get_clock().now().nanoseconds


class MeasurementPublisher:
    """The measured states of the node that owns the plant, on the actuation layer's outputs of the schedule:
    every tick /ehm/cylinder_states (first: the controller waits for it) and /ehm/hydraulics; on planner ticks
    the planner-rate states; in lockstep /clock and the state batches (closed on planner ticks and after the
    last tick), read by the nodes that need every state but not at once (the arm's command node)."""

    def __init__(self, node: LayerNode, head_area, rod_area):
        from ehm.nodes.convert import StateBatch, StateMessages

        self.node, self.head_area, self.rod_area = node, head_area, rod_area
        self.pubs = {p: node.publisher(p) for p in node.spec.outputs if node.lockstep or p != "state_batches"}
        self.batch = StateBatch(node.names)       # copies the values it is given
        self.messages = StateMessages(node.names, head_area, rod_area)

    def publish(self, k: int, ns: int, meas, tipping_moment: float = 0.0) -> None:
        from rosgraph_msgs.msg import Clock

        from ehm.nodes.convert import ns_to_time

        node = self.node
        js, hs = self.messages.fill(ns, meas, tipping_moment)
        if node.lockstep:
            self.pubs["cylinder_states"].publish(js)
            self.pubs["hydraulics"].publish(hs)
        else:   # real time: a controller that reads pressures acts once both are there: the state last
            self.pubs["hydraulics"].publish(hs)
            self.pubs["cylinder_states"].publish(js)
        planner_tick = node.schedule.is_planner_tick(k)
        if planner_tick:
            self.pubs["planner_rate_states"].publish(js)
        if node.lockstep:
            self.pubs["clock"].publish(Clock(clock=ns_to_time(ns)))
            self.batch.add(ns, js)
            if planner_tick or k >= node.setup.n_ticks:
                self.pubs["state_batches"].publish(self.batch.message())
                self.batch.clear()


class StartGate:
    """Start-up and end of the node that owns time (actuation), both modes: ``start()`` is called once the
    node is active (a managed node, :mod:`ehm.nodes.managed`) and every ``node.wait_for`` condition
    ("topic:count" subscribers, derived from the schedule) has held for
    ``node.settle_time``; after ``node.startup_timeout`` without that the node fails (exit code 3)."""

    #: Longest wait [s] at the end of a run for the subscribers to acknowledge the last messages.
    END_ACK_TIMEOUT = 2.0

    def __init__(self, node: LayerNode, start: Callable[[], None]):
        self.node, self.start = node, start
        self.started = False
        self._t0, self._t_ready = time.monotonic(), None

    def _ready(self) -> bool:
        if not getattr(self.node, "active", True):   # a managed node starts the lockstep once activated
            return False
        ns = self.node.get_namespace()
        for w in self.node.options.wait_for:   # names as in the default namespace: counted in the node's own
            topic, _, count = w.rpartition(":")
            if self.node.count_subscribers(in_namespace(topic, ns)) < int(count):
                return False
        return not self.node.unmatched_outputs()

    def poll(self) -> bool:
        """True once started (the call that starts returns False: nothing else to do on it)."""
        if self.started:
            return True
        node, now = self.node, time.monotonic()
        if self._ready():
            if self._t_ready is None:
                self._t_ready = now
            elif now - self._t_ready >= node.options.settle_time:
                self.started = True
                node.get_logger().info(f"graph ready: {'lockstep' if node.lockstep else 'real time'} starts")
                self.start()
                if node.ticker is not None:
                    node.ticker.inputs.start_wait()   # a controller silent from the start is overdue too
        elif now - self._t0 > node.options.startup_timeout:
            inactive = "" if getattr(node, "active", True) else \
                f"; the node is not active (lifecycle state '{node.lifecycle_state}')"
            node.get_logger().fatal(f"graph not ready after {node.options.startup_timeout} s "
                                    f"(wait_for {list(node.options.wait_for)}{inactive})")
            node.exit_code = 3
            node.done = True
        return False

    def end(self, publishers: Iterable) -> None:
        """After the last tick: wait (bounded) until every subscriber, the recorder in particular, has
        acknowledged what was published, then let the process end."""
        from rclpy.duration import Duration

        for pub in publishers:
            getattr(pub, "_pub", pub).wait_for_all_acked(Duration(seconds=self.END_ACK_TIMEOUT))
        self.node.done = True


def stamp_ns_of(msg) -> int:
    """The header stamp of a message [ns]."""
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)
