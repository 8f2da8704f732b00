"""Why a layer is stopped: the latched e-stop, a missing operator heartbeat, a publisher without authority,
a managed node that is not active (no ROS import; the node glue is :mod:`ehm.nodes.safety`).

A layer node is *stopped* while any reason holds; stopped, it does what its schedule declares for an
e-stop (:attr:`ehm.sim.schedule.LayerSpec.estop`: valves neutral in the controller and actuation layers,
the planner frozen at the measured state, the command source holding). Each reason is engaged and
released on its own, so a released e-stop does not hide a missing heartbeat and vice versa.

- ``estop``: the operator's e-stop, latched on ``/ehm/estop`` (transient local: a node that starts or
  restarts while it is engaged receives it at once and comes up stopped).
- ``heartbeat``: real time with ``operator.heartbeat_timeout`` > 0 — the configured operator source
  (keyboard teleop, ``scripts/estop.py``) has sent none yet, or none for longer than the timeout.
- ``authority``: a publisher other than the node wired to produce one of the layer's inputs is on its
  topic (:func:`rogue_publishers`); its messages cannot be told apart from the wired node's, so none are
  trusted while it persists.
- ``inactive``: a managed node (controller, actuation: :mod:`ehm.nodes.managed`) that is not in the lifecycle
  state *active* — unconfigured, configured but not activated, deactivated, or in error. configure →
  activate releases it (the valves are enabled); deactivate engages it (valves neutral).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping

#: Layers whose nodes are managed (ROS 2 lifecycle) nodes: not active ⇒ the ``inactive`` reason.
MANAGED_LAYERS = ("controller", "actuation")
#: Reasons a layer can be stopped, in the order they are reported.
REASONS = ("estop", "heartbeat", "authority", "inactive")


class StopReasons:
    """The set of reasons that stop a layer, each with a detail text."""

    def __init__(self):
        self._held: dict[str, str] = {}

    def set(self, reason: str, engaged: bool, detail: str = "") -> bool:
        """Engage or release ``reason``; True if that changed whether it is held (a held reason's detail
        is updated without counting as a change)."""
        if reason not in REASONS:
            raise ValueError(f"unknown stop reason {reason!r} (one of {REASONS})")
        if engaged:
            changed = reason not in self._held
            self._held[reason] = detail
            return changed
        return self._held.pop(reason, None) is not None

    @property
    def stopped(self) -> bool:
        return bool(self._held)

    def held(self) -> dict[str, str]:
        """{reason: detail} of the reasons held now, in :data:`REASONS` order."""
        return {r: self._held[r] for r in REASONS if r in self._held}

    def describe(self) -> str:
        return "; ".join(f"{r}: {d}" if d else r for r, d in self.held().items()) or "running"


@dataclass
class HeartbeatWatch:
    """Absence of the operator's heartbeat: ``expired(t)`` before the first beat (nothing moves until the
    operator source is there) and once more than ``timeout`` [s] passed since the last beat. ``start`` [s]:
    when the watch began (for the reported age). Times on one monotonic clock [s]."""

    timeout: float
    start: float
    last: float | None = None

    def __post_init__(self):
        if not (math.isfinite(self.timeout) and self.timeout > 0):
            raise ValueError(f"heartbeat timeout must be > 0 s, got {self.timeout}")

    def beat(self, t: float) -> None:
        if self.last is None or t > self.last:
            self.last = t

    def age(self, t: float) -> float:
        """Time [s] since the last beat (since ``start`` before the first)."""
        return t - (self.start if self.last is None else self.last)

    def expired(self, t: float) -> bool:
        return self.last is None or t - self.last > self.timeout

    def detail(self, t: float) -> str:
        if self.last is None:
            return f"no operator heartbeat yet ({self.age(t):.2f} s, timeout {self.timeout:g} s)"
        return f"no operator heartbeat for {self.age(t):.2f} s (timeout {self.timeout:g} s)"


def rogue_publishers(publishers: Iterable[tuple[str, str]], authorised: Iterable[str]) -> list[str]:
    """Fully qualified names of the publishers (``(node name, namespace)`` pairs) that are not authorised.
    ``authorised`` holds node names (any namespace) or fully qualified ``/ns/name``."""
    allowed = set(authorised)
    out = []
    for name, ns in publishers:
        fq = (ns.rstrip("/") + "/" + name) if ns else "/" + name
        if name not in allowed and fq not in allowed:
            out.append(fq)
    return sorted(set(out))


def authority_detail(rogues: Mapping[str, list[str]]) -> str:
    """One text for the topics that have publishers without authority: ``topic ← names``."""
    return ", ".join(f"{topic} has publisher(s) without authority {names}" for topic, names in sorted(rogues.items())
                     if names)
