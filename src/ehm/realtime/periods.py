"""The control periods of a real-time run: when each is due, what the plant is stepped with, and the
statistics of a run (no ROS import).

Time model (real-time mode). The actuation node starts the run at wall time t0 [ns] (the ROS clock, i.e.
the system clock, the clock of every message stamp) on the grid of the control period T. Period k is
the interval [t0 + (k−1)·T, t0 + k·T]; the plant state at its end, x_k, is stamped t_k = t0 + k·T (the
sample's own time, whenever it is computed). The plant is stepped over period k once the wall clock has
passed t_k, with the freshest valid command; the controller stamps each command with the stamp of the
state it computed it from. So:

- **fresh**: period k is stepped with a command computed from x_{k−1}, a state at most one period old
  (command stamp = t_{k−1});
- **lateness** of period k: wall time of its step − t_k [ns]; **on time**: lateness < T (stepped before
  the next period is due, so no two periods are ever integrated together);
- **state → command latency**: arrival of a command at the actuation node − its stamp (the stamp of the
  state it answers) [ns].

When the node is behind (a late timer: several periods due at once), it steps each due period
separately, publishes each period's state with its own stamp (the controller and the recorder see every
state; the controller's newest-sample subscription takes the last one) and records each such period as
not fresh: the valve holds its last command over them, as a real valve does. More than
``max_catch_up`` periods behind (the process was stopped, not merely late), the periods beyond are not
simulated: the plant's clock is shifted by them (counted as ``skipped``, logged).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Stamp of "no command" (none arrived yet, or the last one timed out) in the period record.
NO_COMMAND = -1


class PeriodClock:
    """Which periods are due at a wall time. ``t0_ns`` is aligned to the period grid (a multiple of
    ``period_ns``), so that stamps are whole periods of the system clock."""

    def __init__(self, now_ns: int, period_ns: int, max_catch_up: int):
        if period_ns <= 0 or max_catch_up < 1:
            raise ValueError(f"period {period_ns} ns and max_catch_up {max_catch_up} must be > 0")
        self.period_ns = int(period_ns)
        self.t0_ns = -(-int(now_ns) // self.period_ns) * self.period_ns   # next grid point
        self.max_catch_up = int(max_catch_up)
        self.k = 0                  # last period stepped (x_k published)
        self.skipped = 0            # periods not simulated because the node was too far behind

    def stamp(self, k: int) -> int:
        """t_k [ns]."""
        return self.t0_ns + k * self.period_ns

    def until_next(self, now_ns: int) -> int:
        """Time until the next period is due, t_{k+1} − now [ns] (≤ 0: due now)."""
        return self.stamp(self.k + 1) - int(now_ns)

    def due(self, now_ns: int) -> int:
        """Periods due now (each to be stepped). Beyond ``max_catch_up`` the clock is shifted (skipped)."""
        n = (int(now_ns) - self.t0_ns) // self.period_ns - self.k
        if n > self.max_catch_up:
            lost = n - self.max_catch_up
            self.t0_ns += lost * self.period_ns
            self.skipped += lost
            n = self.max_catch_up
        return max(n, 0)


class PeriodLog:
    """Per-period record of a real-time run, preallocated (nothing is allocated inside a period).

    Columns [ns]: ``stamp`` t_k, ``stepped`` wall time of the step, ``command`` stamp of the command used
    (NO_COMMAND if none), ``arrival`` wall time that command arrived."""

    COLUMNS = ("stamp", "stepped", "command", "arrival")

    def __init__(self, capacity: int):
        self.capacity = int(capacity)
        self.data = np.full((self.capacity, 4), NO_COMMAND, dtype=np.int64)
        self.n = 0
        self.dropped = 0

    def record(self, stamp: int, stepped: int, command: int, arrival: int) -> None:
        if self.n >= self.capacity:
            self.dropped += 1
            return
        row = self.data[self.n]
        row[0], row[1], row[2], row[3] = stamp, stepped, command, arrival
        self.n += 1

    def array(self) -> np.ndarray:
        return self.data[: self.n]

    def save(self, path, period_ns: int, skipped: int = 0) -> None:
        np.savez(path, periods=self.array(), period_ns=np.int64(period_ns), skipped=np.int64(skipped))


@dataclass
class PeriodStats:
    """Statistics of a run's periods (times in ms)."""

    periods: int
    fresh_on_time: float        # share of periods stepped on time with a fresh command
    fresh: float                # share stepped with a fresh command
    on_time: float              # share stepped on time
    lateness_ms: tuple[float, float, float, float]     # p50, p99, p99.9, max
    latency_ms: tuple[float, float, float]             # state -> command, p50, p99, p99.9
    no_command: int             # periods stepped without any valid command (neutral)
    skipped: int

    def row(self) -> list[str]:
        lat, lag = self.lateness_ms, self.latency_ms
        return [f"{100 * self.fresh_on_time:.2f}", *(f"{v:.3f}" for v in lat), *(f"{v:.3f}" for v in lag),
                str(self.no_command), str(self.skipped)]


def period_stats(periods: np.ndarray, period_ns: int, skipped: int = 0, skip_first: int = 0) -> PeriodStats:
    """:class:`PeriodStats` of a period record (``PeriodLog.array()``), leaving out its first
    ``skip_first`` periods (the controller's start-up)."""
    p = np.asarray(periods, dtype=np.int64)[skip_first:]
    if p.shape[0] < 2:
        raise ValueError("fewer than two periods recorded")
    stamp, stepped, command, arrival = p.T
    late = stepped - stamp
    on_time = late < period_ns
    fresh = command >= stamp - period_ns
    has = command != NO_COMMAND
    lat = (arrival[has] - command[has]) / 1e6
    q = lambda a, qs: tuple(float(v) for v in np.percentile(a, qs)) if a.size else (float("nan"),) * len(qs)  # noqa: E731
    return PeriodStats(periods=int(p.shape[0]), fresh_on_time=float(np.mean(on_time & fresh)),
                       fresh=float(np.mean(fresh)), on_time=float(np.mean(on_time)),
                       lateness_ms=(*q(late / 1e6, [50, 99, 99.9]), float(late.max() / 1e6)),
                       latency_ms=q(lat, [50, 99, 99.9]), no_command=int(np.sum(~has)), skipped=int(skipped))


def load_stats(path, skip_first: int = 0) -> PeriodStats:
    with np.load(path) as z:
        return period_stats(z["periods"], int(z["period_ns"]), int(z["skipped"]), skip_first)
