"""Per-tick input buffering for the lockstep graph (no ROS import).

Messages are filed by the control tick k of their stamp. A node processes tick k once every input it
needs for k has arrived; inputs that do not arrive within a wall-clock timeout are declared missing so
that a dead upstream node never blocks the graph (the node then applies its documented fallback).
"""

from __future__ import annotations

import time
from typing import Any, Iterable


class TickInputs:
    """Messages by (input name, tick)."""

    def __init__(self):
        self._data: dict[str, dict[int, Any]] = {}
        self._since: float | None = None
        #: inputs declared missing after a timeout: later ticks do not wait for them again until one arrives
        self.dead: set[str] = set()

    def put(self, key: str, k: int, msg: Any) -> None:
        self._data.setdefault(key, {})[k] = msg
        self.dead.discard(key)
        if self._since is None:      # the first tick's wait starts with its first input
            self._since = time.monotonic()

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
        return (time.monotonic() if now is None else now) - self._since

    def start_wait(self) -> None:
        self._since = time.monotonic()
