"""Several layer nodes in one process on one executor, as a ROS 2 component container holds components:

    python -m ehm.nodes.container controller actuation --ros-args -r __ns:=/ehm \
        --params-file controller.yaml --params-file actuation.yaml

Each node stays a node of its own (its name, parameters, topics, lifecycle services, diagnostics); only the
process and the executor are shared, so a message between them is delivered without a wake-up of another
process. Each parameters file must be keyed by its node's name (``/**/controller``: the runner writes them
so when it composes, :meth:`ehm.runner.GraphRun.start`), since every file of the process's command line is
read by every node in it. The real-time profile is the process's (the runner hands it that of the group's
first node in the chain's order, :data:`ehm.runner.PROFILE_NODES`).

Composable: the four layer nodes (:data:`COMPOSABLE`). The recorder (a polling node that takes in batches)
and the CAN bridge (its own 1 kHz loop on the bus) keep a process of their own.
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence


def _factories() -> dict[str, Callable]:
    from ehm.nodes.actuation import ActuationNode
    from ehm.nodes.command import CommandNode
    from ehm.nodes.controller import ControllerNode
    from ehm.nodes.planner import PlannerNode

    return {"command": CommandNode, "planner": PlannerNode, "controller": ControllerNode,
            "actuation": ActuationNode}


#: The nodes a container can hold, in the graph's order.
COMPOSABLE = ("command", "planner", "controller", "actuation")


def check_group(nodes: Sequence[str]) -> tuple[str, ...]:
    """The group ``nodes`` as a tuple; ValueError unless it names at least two different composable nodes."""
    group = tuple(nodes)
    unknown = sorted(set(group) - set(COMPOSABLE))
    if unknown:
        raise ValueError(f"compose: {unknown} cannot be composed; composable nodes: {list(COMPOSABLE)}")
    if len(set(group)) != len(group):
        raise ValueError(f"compose: a node named twice in {list(group)}")
    if len(group) < 2:
        raise ValueError(f"compose: a group needs at least two nodes, got {list(group)}")
    return group


def main(argv=None) -> int:
    import rclpy

    from ehm.nodes.process import run_nodes

    argv = list(sys.argv if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("nodes", nargs="+", choices=COMPOSABLE, help="the nodes of this process")
    a = ap.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    try:
        group = check_group(a.nodes)
    except ValueError as exc:
        ap.error(str(exc))
    factories = _factories()
    return run_nodes([factories[n] for n in group], argv)


if __name__ == "__main__":
    sys.exit(main())
