"""Freshness of the sensor data at the control rate: the share of control periods in which the bridge held a
fresh sample (no ROS import).

The run's time axis is cut into control periods of ``period`` [s] from ``start``. A period is *fresh* when
an update of the bridge ran inside it and, at that update, the newest position frame had been received at
most ``cycle + tolerance`` earlier (``cycle``: the frame's DBC cycle time; the data the controller gets is
then from this or the previous frame cycle). A period without any update (the bridge's loop was late or
skipped it) is not fresh. The same measure as :func:`ehm.hardware.bench.run_realtime` (``fresh_1_cycle``),
except that skipped periods count against it here.
"""

from __future__ import annotations

import math

import numpy as np

#: Slack on top of one frame cycle [s] for the phase jitter of two 1 kHz loops on one host (0.1 ms:
#: a tenth of the 1 ms cycle; the bench's measure uses the same).
DEFAULT_TOLERANCE = 1.0e-4


class FreshnessMeter:
    """See the module docstring.

    Parameters
    ----------
    period : float
        Control period [s].
    cycle : float
        Cycle time of the watched sensor frame [s].
    tolerance : float
        Slack on top of ``cycle`` [s].
    """

    def __init__(self, period: float, cycle: float, tolerance: float = DEFAULT_TOLERANCE):
        if not (period > 0 and cycle > 0 and tolerance >= 0):
            raise ValueError(f"need period > 0, cycle > 0, tolerance >= 0 [s], got {period}, {cycle}, {tolerance}")
        self.period = float(period)
        self.cycle = float(cycle)
        self.tolerance = float(tolerance)
        self.start: float | None = None
        self._last_sample = -math.inf
        self._fresh = bytearray()        # per period since the start: 1 if fresh (O(1) per update)
        self._updated = bytearray()      # per period: 1 if an update ran in it
        self._lateness: list[float] = []
        self._last_index = -1
        self.now = -math.inf
        self.longest_gap = 0.0           # longest time between two counted updates [s]

    def begin(self, now: float) -> None:
        """Start counting periods at ``now`` [s] (the first period is [now, now + period))."""
        self.start = float(now)
        self._fresh = bytearray()
        self._updated = bytearray()
        self._lateness.clear()
        self._last_index = -1
        self.longest_gap = 0.0

    def update(self, now: float, new_sample: bool) -> bool:
        """Record one bridge update at ``now`` [s]; ``new_sample``: a position frame arrived in it.
        Returns whether the data is fresh at ``now``."""
        if self.start is not None and self.now >= self.start:
            self.longest_gap = max(self.longest_gap, now - self.now)
        self.now = now
        if new_sample:
            self._last_sample = now
        fresh = now - self._last_sample <= self.cycle + self.tolerance
        if self.start is None or now < self.start:
            return fresh
        k = int((now - self.start) / self.period)
        if k >= len(self._updated):
            grow = k + 1 - len(self._updated)
            self._updated.extend(bytes(grow))
            self._fresh.extend(bytes(grow))
        self._updated[k] = 1
        if fresh:
            self._fresh[k] = 1
        if k != self._last_index:
            self._lateness.append(now - (self.start + k * self.period))
            self._last_index = k
        return fresh

    def age(self, now: float) -> float:
        """Time since the newest position frame arrived [s] (inf before the first)."""
        return now - self._last_sample

    def periods(self, until: float | None = None) -> int:
        """Whole periods from the start to ``until`` (default: the last update) [-]."""
        if self.start is None:
            return 0
        t = self.now if until is None else until
        return max(int((t - self.start) / self.period + 1e-9), 0)

    def shares(self, until: float | None = None) -> tuple[int, float, float]:
        """(whole periods so far, share of them fresh, share without any update) — cheap enough for every
        diagnostics message."""
        n = self.periods(until)
        if not n:
            return 0, math.nan, math.nan
        fresh = self._fresh[:n].count(1)
        updated = self._updated[:n].count(1)
        return n, fresh / n, (n - updated) / n

    def summary(self, until: float | None = None) -> dict:
        """``periods`` (whole periods so far), ``fresh`` (share of them that were fresh), ``skipped``
        (share without any update), lateness of the first update in each period [ms] (p50, p99, max), the
        longest time between two updates [ms]."""
        n, fresh, skipped = self.shares(until)
        lat = np.asarray(self._lateness) * 1e3
        q = (lambda p: float(np.percentile(lat, p)) if lat.size else math.nan)
        return {"periods": n, "fresh": fresh, "skipped": skipped,
                "lateness_ms": {"p50": q(50), "p99": q(99), "max": float(lat.max()) if lat.size else math.nan},
                "longest_gap_ms": self.longest_gap * 1e3, "cycle_ms": self.cycle * 1e3,
                "tolerance_ms": self.tolerance * 1e3}
