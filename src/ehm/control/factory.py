"""``make_controller(kind, params, names)``: build any motion controller from its config section."""

from __future__ import annotations

from typing import Mapping, Sequence

from ehm.config import ConfigError
from ehm.control.arc import AdaptiveRobustController
from ehm.control.flow import LightweightController, OpenLoopFeedforward
from ehm.control.pid import PidController

#: Controller kinds understood by :func:`make_controller`.
KINDS = ("arc", "drc", "lightweight", "open_loop", "pid")


def make_controller(kind: str, params: Mapping, names: Sequence[str]):
    """Build a motion controller.

    Parameters
    ----------
    kind : {"arc", "drc", "lightweight", "open_loop", "pid"}
        "arc" is C1; "drc" is C2 (the ARC law with adaptation forced off, whatever ``adapt`` says);
        "lightweight" and "open_loop" (C3) command flow; "pid" commands spool or flow per its ``mode``.
    params : mapping
        The controller's section of a YAML file (``config/control/<kind>.yaml``; "drc" reads the
        ARC section).
    names : sequence of str
        Cylinder names, in signal-array order; each must have an entry under ``cylinders``.

    Returns
    -------
    AdaptiveRobustController | LightweightController | OpenLoopFeedforward | PidController

    Raises
    ------
    ConfigError
        Unknown kind (key ``kind``), or a missing/unknown/mistyped/out-of-range key in ``params``.
    ValueError
        Invalid ``names`` (empty, duplicates, not strings).
    """
    if kind == "arc":
        return AdaptiveRobustController.from_mapping(params, names, adapt=True)
    if kind == "drc":
        return AdaptiveRobustController.from_mapping(params, names, adapt=False)
    if kind == "lightweight":
        return LightweightController.from_mapping(params, names)
    if kind == "open_loop":
        return OpenLoopFeedforward.from_mapping(params, names)
    if kind == "pid":
        return PidController.from_mapping(params, names)
    raise ConfigError("kind", f"unknown controller kind {kind!r} (allowed: {list(KINDS)})")


def controller_class(kind: str):
    """The class :func:`make_controller` builds for ``kind`` (its class attributes, e.g.
    ``reads_pressures``, without building it); None for a kind it does not know."""
    return {"arc": AdaptiveRobustController, "drc": AdaptiveRobustController,
            "lightweight": LightweightController, "open_loop": OpenLoopFeedforward,
            "pid": PidController}.get(kind)
