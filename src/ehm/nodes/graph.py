"""What every ehm node reads from its parameters: the scenario and its own options (no algorithm code).

The run script writes, for each node, ``ros__parameters = flatten({"scenario": <run mapping>,
"node": <node options>})``. Each node rebuilds its core objects from the scenario with
:mod:`ehm.sim.build`, exactly as the offline loop does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from ehm.config import ConfigError, from_mapping
from ehm.sim.schedule import Schedule, layer_specs
from ehm.sim.scenario import Scenario, scenario_from_mapping


#: Lifecycle transitions whose callback the fault injection of NodeOptions can make hang or fail.
FAULT_TRANSITIONS = ("configure", "activate", "deactivate", "cleanup")


@dataclass(frozen=True)
class NodeOptions:
    """Options shared by the ehm nodes (``node:`` section of their parameters).

    executor: "single" | "events". input_timeout [s]: an input older than this counts as stale
    (sim time in lockstep mode, wall time in realtime mode). wait_for: start-up conditions of the
    actuation node, "topic:count" = at least count subscribers on topic (lockstep starts when all hold).
    startup_timeout / lockstep_timeout [s wall]: give up waiting for the graph / apply a neutral valve
    command if the controller's command for a tick does not arrive within this time.
    best_effort: best-effort QoS on the control topics (/ehm/planned, /ehm/valve_commands,
    /ehm/cylinder_states, /ehm/hydraulics) instead of reliable; all nodes of a graph must agree.
    drop_fraction / drop_seed: fault injection — each message this node publishes on a control topic is
    dropped with this probability (seeded); real-time mode only (the lockstep needs every message).
    period_record: real time, actuation node: file (npz) for the record of every control period
    (:class:`ehm.realtime.periods.PeriodLog`); empty: none.
    authorised_publishers: node names (or /ns/name) that may publish on the controller's and the actuation
    node's inputs besides the node wired to (a test driver or a hardware-in-the-loop tool;
    :mod:`ehm.nodes.safety`).
    managed: (controller, actuation) True: the node starts unconfigured and stopped (valves neutral) and waits
    for configure → activate through its lifecycle services (``<node>/change_state``; the runner's
    lifecycle manager :mod:`ehm.nodes.lifecycle_manager` drives them); False: it configures and activates
    itself at start (a node started by hand, a test). fault_transition / fault_kind: fault injection — the
    callback of this lifecycle transition (configure | activate | deactivate | cleanup) hangs until the
    process is asked to stop ("hang": SIGINT/SIGTERM of a node process, for process runs) or fails ("fail").
    wait_for_active: real time, CAN bridge node: the managed nodes (names in the graph's namespace) that must
    report ``active`` before the run starts, besides ``wait_for`` (:mod:`ehm.nodes.active_watch`; the runner
    sets the controller over CAN).
    """

    executor: str = "single"
    input_timeout: float = 0.05
    wait_for: tuple[str, ...] = ()
    startup_timeout: float = 60.0
    lockstep_timeout: float = 2.0
    settle_time: float = 0.5
    best_effort: bool = False
    drop_fraction: float = 0.0
    drop_seed: int = 0
    period_record: str = ""
    authorised_publishers: tuple[str, ...] = ()
    managed: bool = False
    wait_for_active: tuple[str, ...] = ()
    fault_transition: str = ""
    fault_kind: str = "hang"

    def validate(self):
        if not 0.0 <= self.drop_fraction < 1.0:
            raise ValueError(f"drop_fraction must be in [0, 1), got {self.drop_fraction}")
        if self.executor not in ("single", "events"):
            raise ValueError(f"executor must be 'single' or 'events', got {self.executor!r}")
        for name in ("input_timeout", "startup_timeout", "lockstep_timeout"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 s, got {getattr(self, name)}")
        if self.fault_transition not in ("", *FAULT_TRANSITIONS):
            raise ValueError(f"fault_transition must be one of {FAULT_TRANSITIONS} (or empty), "
                             f"got {self.fault_transition!r}")
        if self.fault_kind not in ("hang", "fail"):
            raise ValueError(f"fault_kind must be 'hang' or 'fail', got {self.fault_kind!r}")
        for name in self.wait_for_active:
            if not isinstance(name, str) or not name or "/" in name:
                raise ValueError(f"wait_for_active entries are node names in the graph's namespace, got {name!r}")
        for w in self.wait_for:
            topic, _, count = w.rpartition(":")
            if not topic or not count.isdigit():
                raise ValueError(f"wait_for entries are 'topic:count', got {w!r}")


@dataclass
class NodeSetup:
    scenario: Scenario
    options: NodeOptions
    period_ns: int
    #: the declared tick schedule (ehm.sim.schedule): rates, inputs, fallbacks of every layer
    schedule: Schedule

    @property
    def lockstep(self) -> bool:
        return self.scenario.mode == "sim"

    @property
    def n_ticks(self) -> int:
        return self.schedule.n_ticks


def node_setup(config: Mapping[str, Any]) -> NodeSetup:
    """Parse a node's nested parameter mapping (ConfigError naming the key)."""
    if "scenario" not in config:
        raise ConfigError("scenario", "missing: the node needs the scenario written by scripts/run.py")
    sc = scenario_from_mapping(config["scenario"])
    opts = from_mapping(NodeOptions, config.get("node", {}), "node")
    if opts.drop_fraction > 0 and sc.mode == "sim":
        raise ConfigError("node.drop_fraction", "message-loss injection needs mode: realtime (the lockstep "
                                                "graph waits for every message of a tick)")
    schedule = layer_specs(sc)
    return NodeSetup(sc, opts, schedule.period_ns, schedule)
