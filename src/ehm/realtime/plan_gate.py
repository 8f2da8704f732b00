"""Which planned sample a real-time controller may use for a state (no ROS import)."""

from __future__ import annotations


class PlanGate:
    """Real time: the planned samples a controller may use for a state stamped t — the newest one stamped
    at or before t. A plan stamped after the state (the planner ran between the state's sample time and
    the controller's computation) waits for the next state instead of being treated as if it were of the
    state's time (the propagator holds a sample from the future at τ = 0, an error of ẋ_p·(t0 − t)).
    At most two samples are held: the one in force and the newest."""

    def __init__(self):
        self._pending: list[tuple[float, object]] = []

    def put(self, t: float, sample) -> None:
        """A sample stamped ``t`` [s] (newest last; an older stamp than the newest is ignored)."""
        if self._pending and t <= self._pending[-1][0]:
            return
        self._pending.append((float(t), sample))
        if len(self._pending) > 2:
            self._pending.pop(0)

    def take(self, t: float):
        """(stamp, sample) newly in force for a state stamped ``t`` [s], or None (none new)."""
        found = None
        while self._pending and self._pending[0][0] <= t:
            found = self._pending.pop(0)
        return found
