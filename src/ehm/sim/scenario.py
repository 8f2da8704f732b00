"""Scenario files: one YAML per run (machine, layers' parameters, command source, disturbances, duration).

A scenario is the single source from which the run script writes every node's ``ros__parameters``
and from which the offline loop (:mod:`ehm.sim.loop`) builds the same core objects. Layout::

    name: case1_constrained
    description: "..."
    duration: 6.0                 # [s] of (sim) time
    mode: sim                     # sim: lockstep on sim time | realtime: wall-clock timers
    rates: {control: 1000.0, planner: 100.0, command: 20.0}   # [Hz]; integer ratios required
    plant:
      kind: cylinder              # cylinder | arm
      machine: config/machine/single_cylinder.yaml   # (arm: wheel_loader_arm.yaml)
      hydraulics: null            # arm only: config/machine/wheel_loader_hydraulics.yaml
      overrides: {}               # deep-merged onto the machine file's plant section
      force_profile: []           # external force components (ehm.plant.ForceProfile)
      initial_position: [0.05]    # cylinder positions at t = 0 [m], or for the arm
      initial_pose: []            #   the tool pose [x, z, pitch] at t = 0 (through the IK)
      seed: 0                     # sensor-noise RNG seed
    command: {mode: profile, reference_hold: soh, profile: {...}}   # or task / teleop / trajectory: {...}
                                  # reference_hold: zoh | foh | soh (ehm.sim.layers.PlanningLayer)
    planner: {v_min: [...], v_max: [...], a_min: [...], a_max: [...], synchronised: false,
              pump_flow_max: null, backend: auto}          # backend: auto | numba | python (ehm.jit)
    controller: {kind: arc, params_file: null, overrides: {}}       # params_file default config/control/<kind>.yaml
    actuation: {kind: sim}        # sim: the actuation node's plant | can: the CAN bridge node (ActuationConfig)
    variants: {C1: {controller: {kind: arc}}, C2: {controller: {kind: drc}}}   # optional

``variants`` name runs that differ from the base by a deep-merged patch (C1 vs C2 ...); a scenario
without variants is a single run named after the scenario.

Self-contained runs: :func:`resolve_scenario` puts the content of every file a run names into the mapping
(``plant.machine_data``, ``plant.hydraulics_data``, ``controller.params_data``: the whole files, as
loaded); a resolved mapping needs no ``config/`` checkout, and it is what the nodes receive. Where those
keys are set, the files are not read.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Optional

from ehm.config import CONFIG_DIR, REPO_ROOT, ConfigError, deep_merge, from_mapping, load_yaml, resolve_path
from ehm.jit import check_backend


@dataclass(frozen=True)
class Rates:
    """Layer rates [Hz]: control (actuation + controller), planner, command. Integer ratios."""

    control: float = 1000.0
    planner: float = 100.0
    command: float = 20.0

    def validate(self):
        for name in ("control", "planner", "command"):
            if getattr(self, name) <= 0:
                raise ValueError(f"rates.{name} must be > 0 Hz, got {getattr(self, name)}")
        for fast, slow in (("control", "planner"), ("planner", "command")):
            r = getattr(self, fast) / getattr(self, slow)
            if r < 1 or abs(r - round(r)) > 1e-9:
                raise ValueError(f"rates.{fast}/rates.{slow} must be a whole number >= 1, got {r}")

    @property
    def control_period(self) -> float:
        return 1.0 / self.control

    @property
    def planner_every(self) -> int:
        """Control ticks per planner tick."""
        return int(round(self.control / self.planner))

    @property
    def command_every(self) -> int:
        """Control ticks per command tick."""
        return int(round(self.control / self.command))


@dataclass(frozen=True)
class PlantConfig:
    kind: Literal["cylinder", "arm"]
    machine: str
    hydraulics: Optional[str] = None
    overrides: dict[str, Any] = field(default_factory=dict)
    force_profile: tuple[dict[str, Any], ...] = ()
    initial_position: tuple[float, ...] = ()
    initial_pose: tuple[float, ...] = ()
    seed: int = 0
    #: the machine / hydraulics file's content (set by :func:`resolve_scenario`; empty: read the file)
    machine_data: dict[str, Any] = field(default_factory=dict)
    hydraulics_data: dict[str, Any] = field(default_factory=dict)

    def machine_mapping(self) -> dict:
        """The machine file's content (inline if resolved)."""
        return self.machine_data or load_yaml(resolve_path(self.machine))

    def hydraulics_mapping(self) -> dict:
        """The hydraulics file's content (inline if resolved); ConfigError if the plant has none."""
        if self.hydraulics_data:
            return self.hydraulics_data
        if not self.hydraulics:
            raise ConfigError("plant.hydraulics", "the arm needs a hydraulics file")
        return load_yaml(resolve_path(self.hydraulics))

    def validate(self):
        if bool(self.initial_position) == bool(self.initial_pose):
            raise ValueError("give exactly one of initial_position (cylinder positions [m]) or "
                             "initial_pose (arm tool pose [x, z, pitch])")
        if self.initial_pose and (self.kind != "arm" or len(self.initial_pose) != 3):
            raise ValueError("initial_pose is [x, z, pitch] and only for the arm")


@dataclass(frozen=True)
class CommandConfig:
    mode: Literal["profile", "task", "teleop", "trajectory"]
    reference_hold: Literal["zoh", "foh", "soh"] = "soh"
    profile: dict[str, Any] = field(default_factory=dict)
    task: dict[str, Any] = field(default_factory=dict)
    teleop: dict[str, Any] = field(default_factory=dict)
    #: trajectory goals (FollowJointTrajectory, scheduled goals): ehm.command.goal_source
    trajectory: dict[str, Any] = field(default_factory=dict)

    @property
    def params(self) -> dict:
        return getattr(self, self.mode)


@dataclass(frozen=True)
class PlannerConfig:
    v_min: tuple[float, ...]
    v_max: tuple[float, ...]
    a_min: tuple[float, ...]
    a_max: tuple[float, ...]
    synchronised: bool = False
    pump_flow_max: Optional[float] = None
    backend: str = "auto"
    #: "manual": v_min … a_max are the bounds; "machine": they are caps, and the bounds in force are
    #: derived from the machine every planner tick (ehm.planning.constrained; pump_flow_max defaults to
    #: the hydraulics' pump)
    bounds: Literal["manual", "machine"] = "manual"
    order: Literal[2, 3] = 2                 # 3: jerk-limited planner (ehm.planning.jerk_filter)
    j_min: tuple[float, ...] = ()            # [m/s³], order 3 only, j_min = -j_max
    j_max: tuple[float, ...] = ()
    tipping_reserve: Optional[float] = None  # [N m] stability reserve (bounds: machine), None: unconstrained
    pump_budget: bool = True                 # bounds: machine: share the pump's flow (False: each section alone)

    def __post_init__(self):
        check_backend(self.backend)
        if (self.order == 3) != bool(self.j_max) or len(self.j_min) != len(self.j_max):
            raise ValueError("j_min and j_max (one per cylinder) are required with order 3 and only then")
        if self.tipping_reserve is not None and self.bounds != "machine":
            raise ValueError("tipping_reserve needs bounds: machine")


@dataclass(frozen=True)
class ControllerConfig:
    kind: Literal["arc", "drc", "lightweight", "open_loop", "pid"]
    params_file: Optional[str] = None
    overrides: dict[str, Any] = field(default_factory=dict)
    #: the params file's content (set by :func:`resolve_scenario`; empty: read the file)
    params_data: dict[str, Any] = field(default_factory=dict)

    @property
    def section(self) -> str:
        """Section of the params file holding this controller's parameters ("drc" reads "arc")."""
        return "arc" if self.kind == "drc" else self.kind

    @property
    def params_path(self) -> str:
        return self.params_file or f"config/control/{self.section}.yaml"

    def params(self) -> dict:
        """The controller's parameter mapping: the ``<section>`` of its params file (default
        ``config/control/<section>.yaml``) deep-merged with the overrides."""
        path = self.params_path
        data = self.params_data or load_yaml(resolve_path(path))
        if self.section not in data:
            raise ConfigError("controller.params_file", f"{path} has no section '{self.section}'")
        return deep_merge(data[self.section], self.overrides)


@dataclass(frozen=True)
class ActuationConfig:
    """Who plays the actuation layer. kind ``sim``: the actuation node steps the simulated plant; ``can``:
    the CAN hardware bridge node (``ehm.nodes.can_bridge``) talks to a valve ECU over the bus of the
    machine file's ``can:`` section (real time only). ecu (kind can): ``simulated`` — scripts/run.py also
    starts the simulated ECU (``python -m ehm.hardware.ecu``) behind the bus; ``machine`` — a real ECU is
    on the bus. ecu_fifo / bridge_fifo: SCHED_FIFO priority of the simulated ECU process / of the bridge
    node's process (0: normal scheduler; where it is not permitted the process warns and runs on the
    normal one). can: patch deep-merged onto the ``can:`` section (e.g. ``{bus: {interface: ehm_loopback,
    channel: case1}}``)."""

    kind: Literal["sim", "can"] = "sim"
    ecu: Literal["simulated", "machine"] = "simulated"
    ecu_fifo: int = 50
    bridge_fifo: int = 40
    can: dict[str, Any] = field(default_factory=dict)

    def validate(self):
        for name in ("ecu_fifo", "bridge_fifo"):
            if not 0 <= getattr(self, name) <= 99:
                raise ValueError(f"{name} must be a SCHED_FIFO priority in [0, 99] (0: normal), "
                                 f"got {getattr(self, name)}")


@dataclass(frozen=True)
class OperatorConfig:
    """The operator's safety inputs (:mod:`ehm.sim.stops`). heartbeat_timeout [s]: in real time, the graph
    stops (every layer's e-stop behaviour) while the operator source has sent no heartbeat on
    /ehm/heartbeat yet, or none for longer than this; 0 = no heartbeat required. Lockstep runs ignore it
    (sim time does not pass while the graph waits). heartbeat_source: the node name of that source
    (``teleop_keyboard``, ``estop``); heartbeats from other nodes are not counted."""

    heartbeat_timeout: float = 0.0
    heartbeat_source: str = "teleop_keyboard"

    def validate(self):
        if not (math.isfinite(self.heartbeat_timeout) and self.heartbeat_timeout >= 0):
            raise ValueError(f"heartbeat_timeout must be >= 0 s (0: none), got {self.heartbeat_timeout}")
        if self.heartbeat_timeout > 0 and not self.heartbeat_source:
            raise ValueError("heartbeat_source must name the node that sends the heartbeat")


@dataclass(frozen=True)
class Scenario:
    name: str
    duration: float
    plant: PlantConfig
    command: CommandConfig
    planner: PlannerConfig
    controller: ControllerConfig
    description: str = ""
    mode: Literal["sim", "realtime"] = "sim"
    rates: Rates = Rates()
    variants: dict[str, Any] = field(default_factory=dict)
    actuation: ActuationConfig = ActuationConfig()
    operator: OperatorConfig = OperatorConfig()

    def validate(self):
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be > 0 s, got {self.duration}")
        if self.actuation.kind == "can" and self.mode != "realtime":
            raise ValueError("actuation.kind 'can' needs mode: realtime (a bus and its ECU run on the wall clock)")

    @property
    def names(self) -> tuple[str, ...]:
        return ("cylinder",) if self.plant.kind == "cylinder" else ("boom", "arm", "tilt")


def load_scenario_mapping(path: str | Path) -> dict:
    return load_yaml(resolve_path(path))


def scenario_from_mapping(data: Mapping[str, Any]) -> Scenario:
    """Validate a scenario mapping (ConfigError naming the key on any problem)."""
    return from_mapping(Scenario, data)


def expand_variants(data: Mapping[str, Any]) -> dict[str, dict]:
    """{run name: full scenario mapping} — one per variant, or the scenario itself if it has none."""
    base = {k: v for k, v in data.items() if k != "variants"}
    variants = data.get("variants") or {}
    if not isinstance(variants, Mapping):
        raise ConfigError("variants", "must be a mapping of run name -> patch")
    if not variants:
        return {str(base.get("name", "run")): base}
    return {str(k): deep_merge(base, v or {}) for k, v in variants.items()}


def resolve_scenario(data: Mapping[str, Any]) -> dict:
    """The run mapping ``data`` with the content of every file it names inline (see the module docstring):
    validated first (ConfigError naming the key); idempotent."""
    sc = scenario_from_mapping(data)
    out = copy.deepcopy(dict(data))
    plant = out.setdefault("plant", {})
    plant["machine_data"] = sc.plant.machine_mapping()
    if sc.plant.hydraulics or sc.plant.hydraulics_data:
        plant["hydraulics_data"] = sc.plant.hydraulics_mapping()
    ctrl = out.setdefault("controller", {})
    ctrl["params_data"] = sc.controller.params_data or load_yaml(resolve_path(sc.controller.params_path))
    if sc.command.mode == "trajectory":   # the goal executor's parameter file too
        from ehm.command.goal_source import resolve_trajectory

        out["command"]["trajectory"] = resolve_trajectory(out["command"].get("trajectory", {}))
    return out


#: the keys :func:`resolve_scenario` adds (section, key)
RESOLVED_KEYS = (("plant", "machine_data"), ("plant", "hydraulics_data"), ("controller", "params_data"))


def unresolved(data: Mapping[str, Any]) -> dict:
    """``data`` without the inline file contents of :func:`resolve_scenario` (the scenario as written)."""
    out = copy.deepcopy(dict(data))
    for section, key in RESOLVED_KEYS:
        if isinstance(out.get(section), dict):
            out[section].pop(key, None)
    if isinstance(out.get("command"), dict) and isinstance(out["command"].get("trajectory"), dict):
        out["command"]["trajectory"].pop("params_data", None)
    return out


def load_runs(path: str | Path) -> dict[str, Scenario]:
    """Load a scenario file and return its validated runs (variants expanded)."""
    data = load_scenario_mapping(path)
    return {name: scenario_from_mapping(m) for name, m in expand_variants(data).items()}
