"""What every layer node does for safety besides its layer: the latched e-stop, the operator heartbeat,
command authority on its inputs, and its status on /diagnostics (the reasons: :mod:`ehm.sim.stops`).

- **E-stop** (/ehm/estop, ``std_msgs/Bool``, transient local depth 1): engaged → the ``estop`` reason.
- **Heartbeat** (real time, ``operator.heartbeat_timeout`` > 0): ``std_msgs/Header`` on /ehm/heartbeat
  with ``frame_id`` = ``operator.heartbeat_source``; checked every :data:`HEARTBEAT_CHECK` s of wall time;
  none for longer than the timeout (or none yet) → the ``heartbeat`` reason.
- **Authority** (controller and actuation layers; the CAN bridge in the actuation node's place uses the
  same :class:`AuthorityWatch` on /ehm/valve_commands): every :data:`AUTHORITY_CHECK` s of wall time the
  number of publishers on each input topic is read from the graph cache (cheap); when it changes, their
  node names are compared with the node wired to publish it (the producing layer of the schedule, the
  CAN bridge in the actuation node's place, by its fully qualified name in the node's own namespace, plus
  ``node.authorised_publishers``). Another publisher →
  the ``authority`` reason, an error log naming it and an ERROR on /diagnostics, until it is gone.
- **Diagnostics**: one ``DiagnosticStatus`` per node on /diagnostics at 1 Hz and on every change of the
  stop reasons: level OK (running), WARN (operator e-stop, a managed node not active), ERROR (heartbeat lost, a publisher without
  authority); key/values: the reasons, rejected inputs, and what the node adds (``diagnostic_values()``).
"""

from __future__ import annotations

import time

from ehm.nodes.topics import TOPICS
from ehm.sim.stops import HeartbeatWatch, StopReasons, authority_detail, rogue_publishers

#: Wall period [s] of the heartbeat check.
HEARTBEAT_CHECK = 0.02
#: Wall period [s] of the publisher-count check of the authority watch.
AUTHORITY_CHECK = 0.05
#: Wall period [s] of the periodic /diagnostics status.
DIAGNOSTICS_PERIOD = 1.0
#: Node name the graph reports for a publisher whose node is not discovered yet.
UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"
#: Longest a publisher with an unknown node name is not judged [s wall] (then it counts as a rogue).
UNKNOWN_NAME_GRACE = 2.0
#: Layers whose inputs are guarded by the authority watch (the 1 kHz chain to the valves).
GUARDED_LAYERS = ("controller", "actuation")


def producer_node_name(schedule, scenario, port: str) -> str | None:
    """ROS node name wired to publish ``port``: its producing layer's node (the CAN bridge for the
    actuation layer over CAN)."""
    layer = schedule.producer(port)
    if layer == "actuation" and scenario.actuation.kind == "can":
        from ehm.hardware.launch import BRIDGE_NODE_NAME

        return BRIDGE_NODE_NAME
    return layer


def fq_name(node, name: str) -> str:
    """The fully qualified name of node ``name`` in the namespace of ``node`` (its own graph's)."""
    return node.get_namespace().rstrip("/") + "/" + name


class AuthorityWatch:
    """Publishers without authority on a node's input topics: ``guarded`` = {topic: authorised node names
    (or /ns/name)}. :meth:`check` reads each topic's publisher count from the graph cache and, where it
    changed, the publishers' names; it returns whether the set of rogues changed."""

    def __init__(self, node, guarded: dict[str, tuple[str, ...]]):
        self.node, self.guarded = node, dict(guarded)
        self._counts: dict[str, int] = {}
        self._rogues: dict[str, list[str]] = {}
        self._unknown_since: dict[str, float] = {}

    def check(self) -> bool:
        changed = False
        now = time.monotonic()
        for topic, allowed in self.guarded.items():
            n = self.node.count_publishers(topic)
            if self._counts.get(topic) == n and topic not in self._unknown_since:
                continue
            self._counts[topic] = n
            infos = self.node.get_publishers_info_by_topic(topic)
            # an endpoint is discovered before its node's name (Fast DDS: "_NODE_NAME_UNKNOWN_" for a
            # moment at start-up): not judged until the name is known, for at most UNKNOWN_NAME_GRACE
            named = [(i.node_name, i.node_namespace) for i in infos if i.node_name != UNKNOWN_NAME]
            if len(named) < len(infos):
                since = self._unknown_since.setdefault(topic, now)
                if now - since < UNKNOWN_NAME_GRACE:
                    infos_judged = named
                else:
                    infos_judged = [(i.node_name, i.node_namespace) for i in infos]
            else:
                self._unknown_since.pop(topic, None)
                infos_judged = named
            rogues = rogue_publishers(infos_judged, allowed)
            if rogues != self._rogues.get(topic, []):
                self._rogues[topic] = rogues
                changed = True
        return changed

    @property
    def rogues(self) -> dict[str, list[str]]:
        """{topic: rogue publishers} of the topics that have any."""
        return {t: r for t, r in self._rogues.items() if r}

    def detail(self) -> str:
        return authority_detail(self._rogues)


class StepTally:
    """What the controller reports on /diagnostics: control ticks, neutral ticks by reason (invalid
    feedback, e-stop, no plan, plan stale), and the share of ticks with a saturated valve command."""

    def __init__(self):
        self.ticks = 0
        self.saturated = 0
        self.neutral: dict[str, int] = {}

    def add(self, step) -> None:
        self.ticks += 1
        if step.neutral:
            self.neutral[step.neutral] = self.neutral.get(step.neutral, 0) + 1
        elif bool(step.output.saturated.any()):
            self.saturated += 1

    def values(self) -> dict[str, str]:
        share = self.saturated / self.ticks if self.ticks else 0.0
        out = {"control_ticks": str(self.ticks), "saturated_share": f"{share:.4f}"}
        out.update({f"neutral_ticks.{r.replace(' ', '_')}": str(n) for r, n in sorted(self.neutral.items())})
        return out


class NodeSafety:
    """The safety inputs and /diagnostics of one :class:`ehm.nodes.adapter.LayerNode`."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = node
        self.stops = StopReasons()
        self._diag_pub = node.create_publisher(DiagnosticArray, TOPICS["diagnostics"], node._qos("operator"))
        node.subscribe("estop", self._on_estop)
        op = node.scenario.operator
        self.heartbeat = None
        if op.heartbeat_timeout > 0:
            if node.lockstep:
                node.get_logger().warn("operator.heartbeat_timeout is a real-time safety input: ignored in "
                                       "lockstep (sim time does not pass while the graph waits)")
            else:
                self.heartbeat = HeartbeatWatch(op.heartbeat_timeout, time.monotonic())
                node.subscribe("heartbeat", self._on_heartbeat)
                node.create_timer(HEARTBEAT_CHECK, self._check_heartbeat)
                now = time.monotonic()    # stopped from the start: no heartbeat yet (logged at the first check)
                self.stops.set("heartbeat", True, self.heartbeat.detail(now))
                node.get_logger().warn(f"stopped until the operator heartbeat of "
                                       f"'{op.heartbeat_source}' arrives (timeout {op.heartbeat_timeout:g} s)")
        self.authority = None
        self._last_authority = -float("inf")
        if node.layer_name in GUARDED_LAYERS:
            guarded = {}
            for spec in node.spec.inputs:
                port = spec.topic_key(node.lockstep)
                wired = producer_node_name(node.schedule, node.scenario, port)
                if wired is not None:   # the wired node of this graph (namespace), not a namesake elsewhere
                    guarded[node.topic(port)] = (fq_name(node, wired), *node.options.authorised_publishers)
            self.authority = AuthorityWatch(node, guarded)
            node.create_timer(AUTHORITY_CHECK, self.check_authority)
        node.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics)

    # -- reasons ---------------------------------------------------------------------------------------
    def set(self, reason: str, engaged: bool, detail: str = "") -> None:
        if not self.stops.set(reason, engaged, detail):
            return
        log = self.node.get_logger()
        if engaged:
            text = f"stopped ({reason}: {detail}): {self.node.spec.estop}"
            (log.warn if reason in ("estop", "inactive") else log.error)(text)
        else:
            log.warn(f"{reason} cleared" + ("" if self.stops.stopped else ": running again")
                     + ("" if not self.stops.stopped else f" (still stopped: {self.stops.describe()})"))
        self.node.on_stop_change()
        self.publish_diagnostics()

    def _on_estop(self, msg) -> None:
        self.set("estop", bool(msg.data), "operator e-stop")

    def _on_heartbeat(self, msg) -> None:
        if msg.frame_id == self.node.scenario.operator.heartbeat_source:
            self.heartbeat.beat(time.monotonic())

    def _check_heartbeat(self) -> None:
        now = time.monotonic()
        self.set("heartbeat", self.heartbeat.expired(now), self.heartbeat.detail(now))

    def stopped(self) -> bool:
        """Whether the node is stopped, with the heartbeat and (at most every AUTHORITY_CHECK s) the
        authority checked now: the node asks on every tick, so a loss takes effect at the next tick even
        when the process is too busy to serve the check timers on time."""
        now = time.monotonic()
        if self.heartbeat is not None and self.heartbeat.expired(now) != ("heartbeat" in self.stops.held()):
            self._check_heartbeat()
        if self.authority is not None and now - self._last_authority >= AUTHORITY_CHECK:
            self.check_authority()
        return self.stops.stopped

    def check_authority(self) -> None:
        self._last_authority = time.monotonic()
        if self.authority.check():
            detail = self.authority.detail()
            self.set("authority", bool(detail), detail + " (its messages ignored)" if detail else "")

    @property
    def rogues(self) -> dict[str, list[str]]:
        return self.authority.rogues if self.authority is not None else {}

    # -- diagnostics -----------------------------------------------------------------------------------
    def publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        node = self.node
        held = self.stops.held()
        if "heartbeat" in held or "authority" in held:
            level, message = DiagnosticStatus.ERROR, self.stops.describe()
        elif held:
            level, message = DiagnosticStatus.WARN, self.stops.describe()
        else:
            level, message = DiagnosticStatus.OK, "running"
        values = {"stopped": str(self.stops.stopped).lower(), "stop_reasons": ",".join(held) or "none",
                  "rejected_inputs": str(node.errors), "mode": "lockstep" if node.lockstep else "realtime",
                  **({"lifecycle_state": node.lifecycle_state} if hasattr(node, "lifecycle_state") else {}),
                  **{k: str(v) for k, v in node.diagnostic_values().items()}}
        status = DiagnosticStatus(level=level, name=f"ehm/{node.layer_name}: {node.get_fully_qualified_name()}",
                                  message=message, hardware_id=node.scenario.name,
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = node.get_clock().now().to_msg()
        self._diag_pub.publish(arr)
