"""Reference propagation between planner samples (zero-order hold on the planned acceleration).

The planner publishes a :class:`~ehm.signals.PlannedSample` at 100 Hz; the motion controller runs at
1 kHz. Between two planner samples the controller needs a reference at its own tick. The
:class:`ReferencePropagator` keeps the latest sample stamped ``t0`` and extrapolates it with constant
acceleration (the planner's own ẍ_p), which is exactly the planner's kinematics over one planner step
when its jerk is piecewise constant and ẍ_p is held:

    x_r(t)  = x_p + ẋ_p·τ + ½·ẍ_p·τ²
    ẋ_r(t)  = ẋ_p + ẍ_p·τ
    ẍ_r(t)  = ẍ_p                          τ = t − t0  [s]
"""

from __future__ import annotations

import math

import numpy as np

from ehm.signals import PlannedSample, Reference


class ReferencePropagator:
    """Hold the latest planned sample and propagate it to the control tick.

    Parameters
    ----------
    names : sequence of str, optional
        Cylinder names; only used to check the sample length (``len(names)`` entries) when given.

    Notes
    -----
    ``reference(t)`` with ``t < t0`` (a sample stamped in the future) uses τ = 0 rather than
    extrapolating backwards. Before the first sample, ``reference`` raises ``RuntimeError`` and
    ``age``/``is_stale`` report infinity/True.
    """

    def __init__(self, names=None):
        self.names = tuple(names) if names is not None else None
        self._sample: PlannedSample | None = None
        self._t0 = math.nan

    @property
    def sample(self) -> PlannedSample | None:
        """The latest planned sample held (or None)."""
        return self._sample

    @property
    def stamp(self) -> float:
        """Stamp t0 [s] of the held sample (NaN if none)."""
        return self._t0

    def set_sample(self, sample: PlannedSample, t0: float) -> None:
        """Store ``sample`` stamped at time ``t0`` [s].

        Raises
        ------
        ValueError
            If ``t0`` is not finite, the arrays have different lengths (or not ``len(names)``), or
            position/velocity/acceleration contain NaN/inf. The previously held sample is kept.
        """
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ValueError(f"sample stamp must be finite, got {t0!r}")
        p, v, a = (np.asarray(sample.position, float), np.asarray(sample.velocity, float),
                   np.asarray(sample.acceleration, float))
        n = p.size if self.names is None else len(self.names)
        if not (p.size == v.size == a.size == n):
            raise ValueError(f"planned sample lengths {p.size}/{v.size}/{a.size}, expected {n}")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            raise ValueError("planned sample contains NaN or inf")
        self._sample = sample
        self._t0 = t0

    def age(self, t: float) -> float:
        """Time since the held sample's stamp, t − t0 [s] (``inf`` when no sample is held)."""
        if self._sample is None:
            return math.inf
        return float(t) - self._t0

    def is_stale(self, t: float, timeout: float) -> bool:
        """True if no sample is held, ``t`` is not finite, or ``age(t) > timeout`` [s]."""
        if not math.isfinite(float(t)):
            return True
        return not (self.age(t) <= float(timeout))

    def reference(self, t: float) -> Reference:
        """Reference at time ``t`` [s] propagated from the held sample with constant ẍ_p.

        Raises
        ------
        RuntimeError
            If no sample has been set.
        ValueError
            If ``t`` is not finite.
        """
        if self._sample is None:
            raise RuntimeError("no planned sample received yet")
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"time must be finite, got {t!r}")
        tau = max(t - self._t0, 0.0)
        s = self._sample
        return Reference(position=s.position + s.velocity * tau + 0.5 * s.acceleration * tau * tau,
                         velocity=s.velocity + s.acceleration * tau,
                         acceleration=s.acceleration.copy())
