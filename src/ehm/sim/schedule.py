"""The tick schedule of the four layers, declared once (no ROS import).

Every control tick k has the time t_k = k · period (integer nanoseconds, :func:`ehm.sim.layers.tick_time`).
A layer acts on the ticks k with ``k % every == 0``; on such a tick it needs the inputs whose own
``every`` divides k (a planner tick needs the state of that tick, and on command ticks also the setpoint
stamped t_k). What a layer does when an input is missing or stale (its *fallback*) and on an e-stop is
declared with it; the code of those fallbacks is in the ROS-free layers of :mod:`ehm.sim.layers`.

One :class:`Schedule` (``layer_specs(scenario)``) drives

- the offline loop (:mod:`ehm.sim.loop`): which layers act on tick k, in the order of :data:`ORDER`;
- the lockstep nodes (``ehm.nodes.adapter``): the inputs each node waits for on its tick, which of them
  may be declared dead after ``node.lockstep_timeout`` (wall) so that a dead upstream node never blocks
  the graph, and which topic each input is read from;
- the runner: the subscriber counts the actuation node waits for before the lockstep starts
  (:meth:`Schedule.wait_for`), including whether the controller reads /ehm/hydraulics at all.

Ports are the topics of the design contract (docs/design.md); ``recorded`` ones are what the recorder
writes to the bag.
"""

from __future__ import annotations

import dataclasses

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from ehm.sim.layers import period_ns_of, tick_time


@dataclass(frozen=True)
class Port:
    """One topic of the graph: key, ROS name (relative: under the graph's namespace, see
    :func:`resolve_topic`), whether the recorder writes it."""

    key: str
    name: str
    recorded: bool = True

    @property
    def topic(self) -> str:
        """The name under the default namespace :data:`DEFAULT_NAMESPACE` (what a user sees by default)."""
        return resolve_topic(self.name, DEFAULT_NAMESPACE)


#: The namespace of a graph unless it is run under another one (``scripts/run.py --namespace NAME``).
DEFAULT_NAMESPACE = "/ehm"
#: The machine-wide ROS tool topics a graph publishes besides its own: absolute under the default namespace
#: (ROS tools find them where they expect them), under the graph's namespace in any other, so that two
#: graphs on one domain do not mix their clocks, transforms and descriptions.
GRAPH_GLOBAL = ("/clock", "/joint_states", "/tf", "/tf_static", "/robot_description")


def resolve_topic(name: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """The fully qualified name of the graph's topic ``name`` in ``namespace``: a relative name goes under
    the namespace (``cylinder_states`` → ``/ehm/cylinder_states``), a name of :data:`GRAPH_GLOBAL` stays as
    it is in the default namespace and goes under any other (``/clock`` → ``/m1/clock``), any other
    absolute name (``/diagnostics``: one topic for every node of the domain, each status names its node)
    stays as it is."""
    ns = namespace.rstrip("/")
    if not name.startswith("/"):
        return f"{ns}/{name}"
    if name in GRAPH_GLOBAL and namespace != DEFAULT_NAMESPACE:
        return f"{ns}{name}"
    return name


def in_namespace(topic: str, namespace: str) -> str:
    """A topic name as it is in the default namespace (``/ehm/cylinder_states``, ``/clock``) → the same topic
    of the graph in ``namespace`` (``/m1/cylinder_states``, ``/m1/clock``); a name outside the graph stays."""
    if topic.startswith(DEFAULT_NAMESPACE + "/"):
        return resolve_topic(topic[len(DEFAULT_NAMESPACE) + 1:], namespace)
    return resolve_topic(topic, namespace)


def to_default_namespace(topic: str, namespace: str) -> str:
    """Inverse of :func:`in_namespace`: a topic of the graph in ``namespace`` → its name in the default one."""
    if namespace == DEFAULT_NAMESPACE:
        return topic
    ns = namespace.rstrip("/")
    if topic.startswith(ns + "/"):
        rest = topic[len(ns):]
        return rest if rest in GRAPH_GLOBAL else DEFAULT_NAMESPACE + rest
    return topic


def check_namespace(namespace: str) -> str:
    """A ROS namespace (``m1`` or ``/m1`` or ``/site/m1``) as its fully qualified form ``/m1``; ValueError
    naming the rule for anything ROS would refuse (empty tokens, characters other than [A-Za-z0-9_], a token
    starting with a digit)."""
    import re

    ns = namespace if namespace.startswith("/") else "/" + namespace
    ns = ns.rstrip("/") if len(ns) > 1 else ns
    tokens = ns.split("/")[1:]
    if ns == "/" or not all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", t) for t in tokens) or "__" in ns:
        raise ValueError(f"namespace {namespace!r} is not a ROS namespace: tokens of letters, digits and '_' "
                         "separated by '/', none empty or starting with a digit (e.g. /m1)")
    return ns


#: The topics of the design contract (relative: under the graph's namespace, default /ehm), by key.
PORTS: dict[str, Port] = {p.key: p for p in (
    Port("cmd_vel", "cmd_vel"),
    Port("setpoints", "setpoints"),
    Port("planned", "planned"),
    Port("valve_commands", "valve_commands"),
    Port("cylinder_states", "cylinder_states"),
    # the states of planner ticks only (the same messages): the lockstep input of the planner and of the
    # rig's command node; not recorded (its content is on /ehm/cylinder_states)
    Port("planner_rate_states", "cylinder_states/planner_rate", recorded=False),
    # the states of the ticks since the last planner tick in one CylinderStateBatch (lockstep): the input of
    # the arm's command node; not recorded either
    Port("state_batches", "cylinder_states/batch", recorded=False),
    Port("hydraulics", "hydraulics"),
    Port("controller_state", "controller_state"),
    Port("ee_desired", "end_effector/desired"),
    Port("ee_measured", "end_effector/measured"),
    Port("estop", "estop"),
    Port("clock", "/clock"),
    # the operator source's heartbeat (real time, operator.heartbeat_timeout > 0) and every node's status
    # (ehm.nodes.safety); not recorded
    Port("heartbeat", "heartbeat", recorded=False),
    Port("diagnostics", "/diagnostics", recorded=False),
)}

#: Topic name by port key under the default namespace (what ``ehm.nodes.common.TOPICS`` always was).
TOPICS: dict[str, str] = {k: p.topic for k, p in PORTS.items()}

#: Order in which the layers act within one control tick (offline loop and lockstep chain alike).
ORDER = ("actuation", "command", "planner", "controller")


@dataclass(frozen=True)
class InputSpec:
    """An input of a layer.

    name: the layer's own name for it. port / realtime_port: its topic key in lockstep / real-time mode.
    every: control ticks between the ticks that need it (0: never waited for, the latest value is used).
    may_die: after ``node.lockstep_timeout`` (wall) without it the layer goes on with ``fallback`` and
    stops waiting for it until it comes back; an input that may not die is always waited for (without it
    there is nothing to act on). fallback: what the layer does without it (documentation of the code in
    :mod:`ehm.sim.layers`).
    """

    name: str
    port: str
    every: int = 0
    may_die: bool = False
    fallback: str = ""
    realtime_port: str | None = None

    def needed_at(self, k: int) -> bool:
        return self.every > 0 and k % self.every == 0

    def topic_key(self, lockstep: bool) -> str:
        return self.port if lockstep or self.realtime_port is None else self.realtime_port


@dataclass(frozen=True)
class LayerSpec:
    """One layer: its node, rate (``every`` control ticks), inputs, outputs, e-stop behaviour."""

    name: str
    every: int
    inputs: tuple[InputSpec, ...]
    outputs: tuple[str, ...]
    estop: str
    #: further subscriptions that are never waited for (e-stop, operator twist, ...): port keys
    listens: tuple[str, ...] = ("estop",)

    def is_tick(self, k: int) -> bool:
        return k % self.every == 0

    def needs(self, k: int) -> list[str]:
        """Names of the inputs tick ``k`` waits for (lockstep)."""
        return [i.name for i in self.inputs if i.needed_at(k)]

    def input(self, name: str) -> InputSpec:
        for i in self.inputs:
            if i.name == name:
                return i
        raise KeyError(f"layer '{self.name}' has no input '{name}'")

    @property
    def may_die(self) -> frozenset[str]:
        return frozenset(i.name for i in self.inputs if i.may_die)

    def subscriptions(self, lockstep: bool) -> list[str]:
        """Port keys this layer's node subscribes to."""
        return [i.topic_key(lockstep) for i in self.inputs] + list(self.listens)


@dataclass(frozen=True)
class Schedule:
    """The declared tick schedule of one scenario run."""

    period_ns: int
    n_ticks: int
    planner_every: int
    command_every: int
    lockstep: bool
    layers: dict[str, LayerSpec] = field(default_factory=dict)
    #: the controller's law reads chamber pressures (its node then needs /ehm/hydraulics)
    reads_pressures: bool = True
    #: the command layer needs the measured state of every tick (the arm: measured tool pose)
    command_takes_every_state: bool = False

    def __getitem__(self, name: str) -> LayerSpec:
        return self.layers[name]

    def time(self, k: int) -> float:
        return tick_time(k, self.period_ns)

    def tick_of(self, ns: int) -> int:
        """Control tick of a stamp [ns]."""
        return ns // self.period_ns

    def is_command_tick(self, k: int) -> bool:
        return k % self.command_every == 0

    def is_planner_tick(self, k: int) -> bool:
        return k % self.planner_every == 0

    def acting(self, k: int) -> list[str]:
        """The layers acting on tick ``k``, in :data:`ORDER`."""
        return [n for n in ORDER if self.layers[n].is_tick(k)]

    def producer(self, port: str) -> str | None:
        """The layer that publishes ``port`` (None: none of the four, e.g. an operator topic)."""
        for n in ORDER:
            if port in self.layers[n].outputs:
                return n
        return None

    def readers(self, port: str, lockstep: bool | None = None) -> list[str]:
        """Layers whose nodes subscribe to ``port``."""
        ls = self.lockstep if lockstep is None else lockstep
        return [n for n in ORDER if port in self.layers[n].subscriptions(ls)]

    def wait_for(self, record: bool, extra_readers: Iterable[str] = ()) -> list[str]:
        """The actuation node's start-up conditions "topic:count" (lockstep): every port a layer
        publishes, with the number of its readers (+1 for the recorder where it is recorded, +1 for each
        entry of ``extra_readers``: a port read by a node outside the schedule, e.g. the description node).
        The counts must be exact: a count of "at least n" that an uncounted reader fills holds while a
        layer is not yet matched, and the tick it misses stalls the lockstep. Names as in the default
        namespace; the node counts them in its own (:func:`in_namespace`)."""
        extra = list(extra_readers)
        unknown = sorted(set(extra) - set(PORTS))
        if unknown:
            raise ValueError(f"extra_readers: unknown port(s) {unknown}")
        out = []
        for n in ORDER:
            for port in self.layers[n].outputs:
                count = (len(self.readers(port, lockstep=True)) + (1 if record and PORTS[port].recorded else 0)
                         + extra.count(port))
                if count or port in _ALWAYS_LISTED:
                    out.append(f"{PORTS[port].topic}:{count}")
        return out


#: ports listed in wait_for even with no reader (count 0: a condition that always holds, kept so the list
#: names every control topic of the lockstep chain)
_ALWAYS_LISTED = ("state_batches", "hydraulics", "cylinder_states", "setpoints", "planned", "valve_commands")


def reads_pressures(kind: str, params=None) -> bool:
    """Whether the controller ``kind``'s law reads the chamber pressures (True where it does not say); a
    class whose answer depends on its parameters (``reads_pressures_of(params)``) is asked with ``params``."""
    from ehm.control.factory import controller_class

    cls = controller_class(kind)
    of = getattr(cls, "reads_pressures_of", None)
    if of is not None and params is not None:
        return bool(of(params))
    return bool(getattr(cls, "reads_pressures", True))


def layer_specs(scenario) -> Schedule:
    """The schedule of a :class:`~ehm.sim.scenario.Scenario` (rates, plant kind, controller kind)."""
    rates = scenario.rates
    P, C = rates.planner_every, rates.command_every
    lockstep = scenario.mode == "sim"
    every_state = scenario.plant.kind == "arm"
    pressures = reads_pressures(scenario.controller.kind, scenario.controller.params())
    # real time too, the command node and the planner read the planner-rate states (100 Hz), not the 1 kHz
    # ones: measured on 2 cores, deserialising every state took each of them 45 % of a CPU
    command_inputs = [InputSpec("state", "planner_rate_states", C,
                                fallback="a state that is invalid skips the tick (no setpoint)")]
    listens = ["estop"]
    if every_state and lockstep:
        listens.insert(0, "state_batches")
    if scenario.command.mode == "teleop":
        listens.insert(0, "cmd_vel")
    controller_inputs = [InputSpec("state", "cylinder_states", 1,
                                   fallback="invalid feedback: valves neutral")]
    if pressures:
        controller_inputs.append(InputSpec("hyd", "hydraulics", 1, fallback="invalid feedback: valves neutral"))
    controller_inputs.append(InputSpec(
        "plan", "planned", P, may_die=True,
        fallback="no plan: the last one is propagated until it is older than node.input_timeout, then "
                 "valves neutral"))
    planner_inputs = [
        InputSpec("state", "planner_rate_states", P,
                  fallback="no valid state to start from: nothing published for the tick"),
        InputSpec("setpoint", "setpoints", C, may_die=True,
                  fallback="keep the last target (its extrapolation rests after one command period)")]
    if getattr(scenario.planner, "bounds", "") == "machine":   # bounds recomputed from each planner tick's state
        planner_inputs.append(InputSpec("hyd", "hydraulics", P,
                                        fallback="a rejected hydraulic state: the last bounds stay in force"))
    layers = {
        "command": LayerSpec(
            "command", C, tuple(command_inputs), ("setpoints", "ee_desired", "ee_measured"),
            estop="hold the measured positions (the source's clock stops); resume where it stopped",
            listens=tuple(listens)),
        "planner": LayerSpec(
            "planner", P, tuple(planner_inputs), ("planned",),
            estop="frozen at the measured state, at rest; after the release it plans from there"),
        "controller": LayerSpec(
            "controller", 1, tuple(controller_inputs), ("valve_commands", "controller_state"),
            estop="valves neutral every tick, the controller's state frozen"),
        "actuation": LayerSpec(
            "actuation", 1,
            (InputSpec("command", "valve_commands", 1, may_die=True,
                       fallback="neutral valve command; after node.lockstep_timeout the run goes on "
                                "without waiting for the controller"),),
            ("cylinder_states", "planner_rate_states", "state_batches", "hydraulics", "clock"),
            estop="valves neutral from the next control period on, whatever the controller sends"),
    }
    period_ns = period_ns_of(rates.control)
    n_ticks = int(math.floor(scenario.duration * rates.control + 1e-9))
    return Schedule(period_ns, n_ticks, P, C, lockstep, layers, pressures, every_state)


def realtime_wait_for_conditions(record: bool, scenario, extra_readers: Iterable[str] = ()) -> list[str]:
    """Subscriber counts ("topic:count") the real-time actuation node (or the CAN bridge node in its
    place) waits for before the run starts: the real-time readers of the state, the hydraulics, the plan
    and the setpoints (+1 each for the recorder, +1 for each entry of ``extra_readers``: a port read by a
    node outside the schedule), so that no period runs before its planner and controller exist."""
    sched = layer_specs(dataclasses.replace(scenario, mode="realtime"))
    extra = list(extra_readers)
    return [f"{PORTS[p].topic}:{len(sched.readers(p, lockstep=False)) + (1 if record and PORTS[p].recorded else 0) + extra.count(p)}"
            for p in ("cylinder_states", "planner_rate_states", "hydraulics", "planned", "setpoints")]


def wait_for_conditions(record: bool, scenario, extra_readers: Iterable[str] = ()) -> list[str]:
    """Subscriber counts the actuation node waits for before the lockstep starts ("topic:count"), derived
    from the scenario's schedule (:meth:`Schedule.wait_for`; ``extra_readers``: ports read by nodes outside
    the schedule)."""
    return layer_specs(scenario).wait_for(record, extra_readers)
