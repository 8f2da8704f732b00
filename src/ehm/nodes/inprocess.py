"""The whole node graph in one process: the same node classes, one executor.

Used by the integration tests (real nodes spun in-process) and by ``scripts/run.py --single-process``
(faster: no inter-process hops). The nodes get exactly the parameters the run script would write.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from ehm.nodes.common import make_executor, parameter_overrides
from ehm.nodes.topics import TOOL_READS, tool_reads
from ehm.sim.schedule import realtime_wait_for_conditions, wait_for_conditions
from ehm.sim.scenario import resolve_scenario, scenario_from_mapping


def build_graph(mapping: Mapping[str, Any], record: Optional[Path] = None, context=None,
                node_options: Optional[Mapping[str, Mapping[str, Any]]] = None, run_name: str = "",
                description: bool = False, namespace: Optional[str] = None, inactive: Iterable[str] = (),
                observers=()) -> dict:
    """Create command, planner, controller, actuation (and a recorder if ``record``) nodes in-process.
    The managed nodes (controller, actuation: :mod:`ehm.nodes.managed`) are created unconfigured and then
    configured and activated, the controller first, as the runner's lifecycle manager does; those named in
    ``inactive`` are left unconfigured (stopped: valves neutral; an inactive actuation node never starts the
    lockstep).
    ``node_options``: {node name or "all": {option: value}} for the ``node:`` section (see NodeOptions).
    ``run_name`` names the run in the bag's run record (default: the scenario's name); ``description``
    adds the description node (ehm.nodes.description); ``namespace``: the graph's ROS namespace (default /ehm);
    ``observers``: tool processes beside the graph whose reads (TOOL_READS) count in the start conditions."""
    from ehm.nodes.actuation import ActuationNode
    from ehm.nodes.command import CommandNode
    from ehm.nodes.controller import ControllerNode
    from ehm.nodes.planner import PlannerNode
    from ehm.nodes.managed import MANAGED_LAYERS
    from ehm.nodes.recorder import RecorderNode
    from rclpy.lifecycle import TransitionCallbackReturn

    if scenario_from_mapping(mapping).actuation.kind == "can":
        raise ValueError("a scenario over CAN (actuation.kind: can) runs its bridge node and simulated ECU as "
                         "processes of their own: run it without --single-process")
    mapping = resolve_scenario(mapping)   # the nodes receive the run with its files inline
    from ehm.sim.schedule import DEFAULT_NAMESPACE, check_namespace

    ns = check_namespace(namespace) if namespace else DEFAULT_NAMESPACE
    extra = dict(node_options or {})
    common = dict(extra.get("all", {}))
    nodes = {}
    if record is not None:
        nodes["recorder"] = RecorderNode(context=context, parameter_overrides=parameter_overrides(
            {"output": str(record), "best_effort": bool(common.get("best_effort", False)),
             "run": {"name": run_name or str(mapping.get("name", "")), "scenario": dict(mapping)}}), namespace=ns)
    classes = {"command": CommandNode, "planner": PlannerNode, "controller": ControllerNode,
               "actuation": ActuationNode}
    if description:
        from ehm.nodes.description import DescriptionNode

        classes = {"description": DescriptionNode, **classes}
    sc = scenario_from_mapping(mapping)
    for name, cls in classes.items():
        opts = {**common, **extra.get(name, {})}
        tools = tool_reads([t for t in classes if t in TOOL_READS] + list(observers))
        if sc.mode == "sim":   # the actuation node starts on them; the others match them first
            opts.setdefault("wait_for", wait_for_conditions(record is not None, sc, tools))
        elif name == "actuation":
            opts.setdefault("wait_for", realtime_wait_for_conditions(record is not None, sc, tools))
        if name == "actuation":
            opts.setdefault("settle_time", 0.2)
        if name in MANAGED_LAYERS:
            opts.setdefault("managed", True)
        cfg = {"scenario": dict(mapping), "node": opts}
        nodes[name] = cls(context=context, parameter_overrides=parameter_overrides(cfg), namespace=ns)
    unknown = sorted(set(inactive) - set(MANAGED_LAYERS))
    if unknown:
        raise ValueError(f"inactive: {unknown} are not managed nodes (those are {list(MANAGED_LAYERS)})")
    for name in MANAGED_LAYERS:
        node = nodes[name]
        if name in inactive or node.active:
            continue
        for transition in ("configure", "activate"):
            ret = getattr(node, f"trigger_{transition}")()
            if ret != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError(f"{node.get_fully_qualified_name()}: transition '{transition}' failed "
                                   f"({ret.to_label()}; state now '{node.lifecycle_state}')")
    return nodes


def graph_executor(nodes: dict) -> str:
    """The executor an in-process graph is spun with by default: "events" in real time (rclpy's events
    executor serves the 1 kHz callbacks of all the process's nodes; with the single-threaded one, whose wait
    set is rebuilt for every callback, case 1 PID recorded 1237 of 3000 states in 3 s and the plan moved
    16 mm instead of 0.33 m), "single" in lockstep (either gives the same bits)."""
    return "single" if nodes["actuation"].lockstep else "events"


def spin_graph(nodes: dict, executor: str | None = None, context=None, timeout: float = 600.0) -> bool:
    """Spin all nodes until the actuation node is done; returns False on timeout. ``executor``: "single"
    | "events" (default: :func:`graph_executor`)."""
    ex = make_executor(executor or graph_executor(nodes), context=context)
    for n in nodes.values():
        ex.add_node(n)
    deadline = time.monotonic() + timeout
    ok = True
    try:
        while not nodes["actuation"].done:
            ex.spin_once(timeout_sec=0.05)   # real time: the actuation node's period timer wakes its steps
            if time.monotonic() > deadline:
                ok = False
                break
    finally:
        if "recorder" in nodes:
            nodes["recorder"].close()
        # take the nodes off the executor before destroying them: destroying a node while an
        # EventsExecutor still listens on it was seen to dead-lock inside Fast DDS (set_listener)
        for n in nodes.values():
            ex.remove_node(n)
        ex.shutdown(timeout_sec=1.0)
        for n in nodes.values():
            n.destroy_node()
    return ok


def run_inprocess(mapping: Mapping[str, Any], record: Optional[Path] = None, executor: str | None = None,
                  timeout: float = 600.0, node_options: Optional[Mapping[str, Mapping[str, Any]]] = None,
                  run_name: str = "", description: bool = False, namespace: Optional[str] = None,
                  observers=()) -> bool:
    """Init rclpy, run the graph of one scenario run in this process, shut down. True if it completed."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        nodes = build_graph(mapping, record, context=ctx, node_options=node_options, run_name=run_name,
                            description=description, namespace=namespace, observers=observers)
        return spin_graph(nodes, executor, context=ctx, timeout=timeout)
    finally:
        rclpy.shutdown(context=ctx)
