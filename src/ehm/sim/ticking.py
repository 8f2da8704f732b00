"""Executing a layer's declared schedule on arriving inputs (no ROS import).

:class:`TickInputs` files the inputs by the control tick k of their stamp. :class:`LayerTicker` runs one
:class:`~ehm.sim.schedule.LayerSpec` in lockstep: it acts on the layer's ticks in order, each once every
input the spec says the tick needs has arrived. An input that the spec lets die (``may_die``) and that does
not arrive within ``timeout`` wall seconds, while the others are there, is declared dead: the tick goes on
without it (the layer applies its fallback) and later ticks do not wait for it until it arrives again. So
a dead upstream node never blocks the graph, and an input that cannot die (the measured state) is always
waited for. The lockstep nodes (``ehm.nodes.adapter``) use exactly this; the offline loop needs no buffering
(all inputs of a tick are there by construction) but acts on the same ticks of the same schedule.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Iterable, Mapping

from ehm.sim.schedule import LayerSpec


class TickInputs:
    """Messages by (input name, tick)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self._data: dict[str, dict[int, Any]] = {}
        self._since: float | None = None
        self._clock = clock
        #: inputs declared missing after a timeout: later ticks do not wait for them again until one arrives
        self.dead: set[str] = set()

    def put(self, key: str, k: int, msg: Any) -> None:
        self._data.setdefault(key, {})[k] = msg
        self.dead.discard(key)
        if self._since is None:      # the first tick's wait starts with its first input
            self._since = self._clock()

    def get(self, key: str, k: int) -> Any:
        return self._data.get(key, {}).get(k)

    def has(self, key: str, k: int) -> bool:
        return k in self._data.get(key, {})

    def missing(self, k: int, keys: Iterable[str]) -> list[str]:
        """Inputs of tick k not yet here (those declared dead are not waited for)."""
        return [key for key in keys if not self.has(key, k) and key not in self.dead]

    def drop_before(self, k: int) -> None:
        """Forget everything stamped before tick k."""
        for d in self._data.values():
            for kk in [kk for kk in d if kk < k]:
                del d[kk]

    def waiting_since(self, now: float | None = None) -> float:
        """Seconds (monotonic) since :meth:`start_wait` was last called."""
        if self._since is None:
            return 0.0
        return (self._clock() if now is None else now) - self._since

    def start_wait(self) -> None:
        self._since = self._clock()


class LayerTicker:
    """Runs ``act(k, inputs)`` on the ticks of ``spec`` in order, k = start, start + every, … < n_ticks.

    ``inputs`` maps the names of the inputs tick k needs to what was put for them (None for a dead input,
    or where None was put: a rejected message that still marks the tick). ``on_dead(k, name)`` is called
    when an input is declared dead (for the log). :meth:`put` files an input and runs what is complete;
    :meth:`watch` (called periodically) declares overdue inputs dead.
    """

    def __init__(self, spec: LayerSpec, n_ticks: int, timeout: float,
                 act: Callable[[int, Mapping[str, Any]], None],
                 on_dead: Callable[[int, str], None] | None = None, clock: Callable[[], float] = time.monotonic,
                 max_ticks: int | None = None):
        self.spec = spec
        self.n_ticks = int(n_ticks)
        self.timeout = float(timeout)
        self.act = act
        self.on_dead = on_dead
        self.inputs = TickInputs(clock)
        self._by_name = {i.name: i for i in spec.inputs}
        self._may_die = spec.may_die
        #: most ticks acted on per :meth:`run` (None: all that are complete); with inputs declared dead,
        #: :meth:`watch` goes on by this many ticks per call (a run without its controller still advances,
        #: at a pace the other nodes can follow)
        self.max_ticks = max_ticks
        self.k = 0
        self.finished = self.n_ticks <= 0

    def put(self, name: str, k: int, value: Any) -> None:
        """File input ``name`` of tick ``k`` (ignored unless the spec needs it on k) and run."""
        spec = self._by_name.get(name)
        if spec is None:
            raise KeyError(f"layer '{self.spec.name}' has no input '{name}'")
        if k < self.k or not spec.needed_at(k):
            return
        self.inputs.put(name, k, value)
        self.run()

    def run(self, force: bool = False) -> None:
        """Act on every tick whose inputs are complete; with ``force``, the inputs that may die and are
        still missing on the current tick are declared dead first."""
        done = 0
        while not self.finished and (self.max_ticks is None or done < self.max_ticks):
            done += 1
            k = self.k
            needs = self.spec.needs(k)
            missing = self.inputs.missing(k, needs)
            if missing and not (force and self._may_die.issuperset(missing)):
                return
            for name in missing:
                self.inputs.dead.add(name)
                if self.on_dead is not None:
                    self.on_dead(k, name)
            self.act(k, {name: self.inputs.get(name, k) for name in needs})
            self.inputs.drop_before(k + 1)
            self.k += self.spec.every
            self.inputs.start_wait()
            force = False
            if self.k >= self.n_ticks:
                self.finished = True

    def overdue(self, now: float | None = None) -> bool:
        """True if the current tick has waited longer than the timeout with every input that cannot die
        present (what is missing may then be declared dead)."""
        if self.finished or self.inputs.waiting_since(now) <= self.timeout:
            return False
        return all(self.inputs.has(n, self.k) for n in self.spec.needs(self.k) if n not in self._may_die)

    def watch(self, now: float | None = None) -> None:
        """Called periodically: declares the overdue inputs dead and goes on; goes on where :meth:`run`
        stopped at ``max_ticks`` with the tick complete (its missing inputs dead)."""
        if self.finished:
            return
        if self.overdue(now):
            self.run(force=True)
        elif not self.inputs.missing(self.k, self.spec.needs(self.k)):
            self.run()
