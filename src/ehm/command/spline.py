"""Piecewise-polynomial interpolation of timed trajectory points (the JointTrajectory convention).

Between consecutive knots (t_k, p_k[, v_k[, a_k]]) each axis follows one polynomial in τ = t − t_k:

- ``linear`` (positions only): p_k + (p_{k+1} − p_k)·τ/T, constant velocity, zero acceleration; the
  velocity jumps at the knots;
- ``cubic`` (positions and velocities): the cubic Hermite polynomial, C¹ at the knots;
- ``quintic`` (positions, velocities, accelerations): the quintic Hermite polynomial, C² at the knots.

These are the interpolations trajectory_msgs/JointTrajectory users expect (ros2_controllers'
JointTrajectoryController picks them the same way). Before the first knot the spline rests at it, after
the last knot at the last one (zero velocity and acceleration). Extremes over a segment are exact: they
are at the segment ends or at the real roots of the derivative in between. No ROS import.
"""

from __future__ import annotations

from typing import Literal, Optional

import numpy as np

Interpolation = Literal["linear", "cubic", "quintic"]

#: A root of a derivative polynomial counts as real when its imaginary part is below this fraction of
#: max(1, |real part|) (numpy's companion-matrix roots of a real double root come out as a pair with a
#: tiny imaginary part).
REAL_ROOT_TOLERANCE = 1e-9


def _hermite(T: float, p0, v0, a0, p1, v1, a1, kind: Interpolation) -> np.ndarray:
    """Coefficients (6, n) in ascending powers of τ of one segment of duration T > 0 [s]."""
    n = len(p0)
    c = np.zeros((6, n))
    dp = p1 - p0
    c[0] = p0
    if kind == "linear":
        c[1] = dp / T
        return c
    c[1] = v0
    if kind == "cubic":
        c[2] = (3.0 * dp / T - 2.0 * v0 - v1) / T
        c[3] = (-2.0 * dp / T + v0 + v1) / (T * T)
        return c
    # quintic Hermite: matches p, v, a at both ends
    c[2] = 0.5 * a0
    T2, T3 = T * T, T * T * T
    c[3] = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T2) / (2.0 * T3)
    c[4] = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T2) / (2.0 * T3 * T)
    c[5] = (12.0 * dp - 6.0 * (v1 + v0) * T - (a0 - a1) * T2) / (2.0 * T3 * T2)
    return c


class PiecewisePolynomial:
    """A trajectory of n axes through m ≥ 1 knots.

    Parameters
    ----------
    times : array_like, shape (m,)
        Knot times [s], strictly increasing.
    positions : array_like, shape (m, n)
    velocities, accelerations : array_like, shape (m, n), optional
        Give velocities for ``cubic``, velocities and accelerations for ``quintic``; ``linear`` ignores
        them.
    kind : {"linear", "cubic", "quintic"}

    Raises
    ------
    ValueError
        Wrong shapes, non-finite values, times not strictly increasing, or a missing derivative that
        ``kind`` needs.
    """

    def __init__(self, times, positions, velocities=None, accelerations=None, kind: Interpolation = "linear"):
        t = np.asarray(times, dtype=float).reshape(-1)
        p = np.asarray(positions, dtype=float)
        if p.ndim != 2 or p.shape[0] != t.size or t.size < 1:
            raise ValueError(f"positions must have shape (len(times), n), got {p.shape} for {t.size} times")
        if kind not in ("linear", "cubic", "quintic"):
            raise ValueError(f"kind must be 'linear', 'cubic' or 'quintic', got {kind!r}")
        m, n = p.shape
        zeros = np.zeros((m, n))
        v = zeros if velocities is None else np.asarray(velocities, dtype=float)
        a = zeros if accelerations is None else np.asarray(accelerations, dtype=float)
        if kind != "linear" and velocities is None:
            raise ValueError(f"'{kind}' interpolation needs velocities")
        if kind == "quintic" and accelerations is None:
            raise ValueError("'quintic' interpolation needs accelerations")
        for name, arr in (("times", t), ("positions", p), ("velocities", v), ("accelerations", a)):
            if name != "times" and arr.shape != (m, n):
                raise ValueError(f"{name} must have shape {(m, n)}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError(f"times must be strictly increasing, got {t.tolist()}")
        self.kind = kind
        self.times = t
        self.n_axes = n
        self._end = (p[-1].copy(), np.zeros(n), np.zeros(n))
        self._start = (p[0].copy(), np.zeros(n), np.zeros(n))
        self.coefficients = np.array([_hermite(t[k + 1] - t[k], p[k], v[k], a[k], p[k + 1], v[k + 1], a[k + 1], kind)
                                      for k in range(m - 1)]).reshape(m - 1, 6, n)

    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def n_segments(self) -> int:
        return len(self.times) - 1

    def segment(self, t: float) -> Optional[int]:
        """Index of the segment containing ``t`` [s] (the right one at a knot), None outside."""
        if t < self.times[0] or t >= self.times[-1]:
            return None
        return int(np.searchsorted(self.times, t, side="right")) - 1

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration), each shape (n,), at time ``t`` [s]."""
        k = self.segment(t)
        if k is None:
            s = self._start if t < self.times[0] else self._end
            return s[0].copy(), s[1].copy(), s[2].copy()
        c = self.coefficients[k]
        tau = t - self.times[k]
        p = ((((c[5] * tau + c[4]) * tau + c[3]) * tau + c[2]) * tau + c[1]) * tau + c[0]
        v = (((5.0 * c[5] * tau + 4.0 * c[4]) * tau + 3.0 * c[3]) * tau + 2.0 * c[2]) * tau + c[1]
        a = ((20.0 * c[5] * tau + 12.0 * c[4]) * tau + 6.0 * c[3]) * tau + 2.0 * c[2]
        return p, v, a

    def _extreme_taus(self, k: int, axis: int, order: int) -> np.ndarray:
        """τ in [0, T_k] where the ``order``-th derivative (0 position, 1 velocity) of an axis can be
        extreme: the ends and the real roots of its derivative inside."""
        T = self.times[k + 1] - self.times[k]
        c = self.coefficients[k, :, axis]
        poly = np.polynomial.Polynomial(c).deriv(order + 1)
        taus = [0.0, T]
        if poly.degree() >= 1 and np.any(poly.coef != 0.0):
            for r in poly.roots():
                if abs(r.imag) <= REAL_ROOT_TOLERANCE * max(1.0, abs(r.real)) and 0.0 < r.real < T:
                    taus.append(float(r.real))
        return np.array(taus)

    def extreme_times(self, k: int, order: int) -> np.ndarray:
        """Times [s] in segment ``k`` (its ends included) where the ``order``-th derivative (0 position,
        1 velocity) of any axis can be extreme."""
        taus = np.concatenate([self._extreme_taus(k, i, order) for i in range(self.n_axes)])
        return np.unique(taus) + self.times[k]

    def position_range(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact (min, max) position of every axis over segment ``k``."""
        lo, hi = np.empty(self.n_axes), np.empty(self.n_axes)
        c = self.coefficients[k]
        for i in range(self.n_axes):
            vals = np.polynomial.polynomial.polyval(self._extreme_taus(k, i, 0), c[:, i])
            lo[i], hi[i] = vals.min(), vals.max()
        return lo, hi

    def velocity_range(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact (min, max) velocity of every axis over segment ``k``."""
        lo, hi = np.empty(self.n_axes), np.empty(self.n_axes)
        for i in range(self.n_axes):
            dc = np.polynomial.polynomial.polyder(self.coefficients[k, :, i])
            vals = np.polynomial.polynomial.polyval(self._extreme_taus(k, i, 1), dc)
            lo[i], hi[i] = vals.min(), vals.max()
        return lo, hi
