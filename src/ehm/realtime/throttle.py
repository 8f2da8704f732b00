"""A log call that costs nothing while it is throttled (no ROS import).

rclpy's ``logger.warn(msg, throttle_duration_sec=…)`` and ``once=True`` look up the caller's frame and
source file (``inspect.getframeinfo``: a file-system access) on *every* call, before the throttle
decides; measured inside the 1 kHz callback of a SCHED_FIFO process on this machine that cost up to
tens of ms per call, which made the loop late, which made it log again. :class:`Throttled` decides first,
from the monotonic clock, and calls the logger only when a line is really written.
"""

from __future__ import annotations

import time


class Throttled:
    """``Throttled(logger, "warn", period)(msg)``: ``logger.warn(msg)`` at most once per ``period`` [s]
    (``period`` = inf: once). ``msg`` may be a callable returning the text, so that nothing is formatted
    while throttled. ``logger`` is anything with info/warn/error methods (an rclpy logger)."""

    SEVERITIES = ("info", "warn", "error")

    def __init__(self, logger, severity: str, period: float):
        if severity not in self.SEVERITIES:
            raise ValueError(f"severity must be one of {self.SEVERITIES}, got {severity!r}")
        self._logger = logger
        self._severity = severity
        self._period = float(period)
        self._last = -float("inf")
        self.suppressed = 0

    def __call__(self, msg) -> bool:
        now = time.monotonic()
        if now - self._last < self._period:
            self.suppressed += 1
            return False
        self._last = now
        text = msg() if callable(msg) else msg
        # one call site per severity: rclpy keys its loggers' call sites and refuses a change of severity
        if self._severity == "info":
            self._logger.info(text)
        elif self._severity == "warn":
            self._logger.warn(text)
        else:
            self._logger.error(text)
        return True
