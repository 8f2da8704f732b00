"""Declared parameters of the layer nodes: what a ROS user sees and may change through the parameter
services (``ros2 param describe/set`` or any client of ``~/set_parameters``).

- ``scenario.*`` and ``node.*`` (the run the node was started with) are **read-only**: a run's scenario
  cannot change under it, so a set is refused with that reason instead of succeeding and changing
  nothing. Each carries a description naming the key; ``node.*`` ones name the unit where it has one.
- **Live** parameters, declared by the node with a descriptor (type, range, unit in the description):
  ``watchdog.input_timeout`` [s] on every layer node (the stale-input age, :class:`NodeOptions`), and
  what a node adds itself (the planner's ``limits.speed_scale`` / ``limits.speed_cap``). A change is
  validated in the set-parameters callback and refused with the reason when invalid; the executor runs it
  between two callbacks of the node, so it takes effect at the next tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable

#: Prefixes of the read-only parameters (the node's run).
FIXED_PREFIXES = ("scenario.", "node.")
#: Units of the node options that have one (for their descriptions).
OPTION_UNITS = {"input_timeout": "s", "startup_timeout": "s wall", "lockstep_timeout": "s wall",
                "settle_time": "s wall", "drop_fraction": "1"}
#: Range of the live watchdog time [s].
INPUT_TIMEOUT_RANGE = (1e-3, 10.0)


@dataclass(frozen=True)
class Live:
    """A live parameter: default, a description with its unit, and a closed range for floats (None: any;
    a list parameter is checked element-wise in the node's own validation)."""

    default: Any
    description: str
    low: float | None = None
    high: float | None = None


def descriptor(name: str, value, live: Live | None = None):
    """The ParameterDescriptor of a parameter: read-only with its key for the fixed ones, with range and
    unit for a live one."""
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

    if live is None:
        key = name.split(".", 1)[1] if "." in name else name
        unit = OPTION_UNITS.get(key) if name.startswith("node.") else None
        what = "node option" if name.startswith("node.") else "scenario key"
        text = f"{what} '{key}'" + (f" [{unit}]" if unit else "") + ": fixed for the run (read-only)"
        return ParameterDescriptor(name=name, description=text, read_only=True)
    d = ParameterDescriptor(name=name, description=live.description, read_only=False)
    if live.low is not None and isinstance(live.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(live.low), to_value=float(live.high),
                                                     step=0.0)]
    return d


def declare_fixed(node) -> int:
    """Re-declare the node's ``scenario.*`` / ``node.*`` parameters read-only with descriptions (they came
    from the params file as undescribed overrides); returns how many."""
    n = 0
    for name, p in list(node._parameters.items()):
        if not name.startswith(FIXED_PREFIXES):
            continue
        value = p.value
        node.undeclare_parameter(name)
        node.declare_parameter(name, value, descriptor(name, value))
        n += 1
    return n


def check_range(name: str, value, live: Live) -> None:
    """ValueError naming the parameter if a float value is not finite or outside the live range."""
    if live.low is None or not isinstance(value, (int, float)) or isinstance(value, bool):
        return
    if not (math.isfinite(value) and live.low <= value <= live.high):
        raise ValueError(f"{name} must be in [{live.low:g}, {live.high:g}], got {value}")


def watchdog_parameters(node) -> tuple[dict[str, Live], Callable[[dict], str]]:
    """The live watchdog parameters of a layer node and their apply function."""
    lo, hi = INPUT_TIMEOUT_RANGE
    params = {"watchdog.input_timeout": Live(
        float(node.options.input_timeout),
        "age [s] from which an input counts as stale (plan → valves neutral; real time: valve command → "
        "neutral); takes effect at the next tick", lo, hi)}

    def apply(changes: dict) -> str:
        value = float(changes["watchdog.input_timeout"])
        check_range("watchdog.input_timeout", value, params["watchdog.input_timeout"])
        node.options = replace(node.options, input_timeout=value)
        return f"watchdog.input_timeout = {value:g} s from the next tick"

    return params, apply
