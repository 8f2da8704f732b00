"""The scalar law of the discrete nonlinear filter for one axis (no state): the acceleration box of the
velocity bounds, the desired acceleration towards the reference, and their clipped combination.

:class:`ehm.planning.nonlinear_filter.NonlinearFilterPlanner` inlines the same arithmetic for speed and
:mod:`ehm.planning.synchronisation` calls it per axis; it lives in a module of its own so that both can
import it without importing each other.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

#: Floor of the braking authority U, as a fraction of (a_max − a_min), used only when the
#: reference acceleration lies outside the bounds (then the nominal U would be ≤ 0).
BRAKE_FLOOR_FRACTION = 1e-6


def _as_float_list(value, n: int | None, name: str) -> list[float]:
    try:
        raw = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    scalar = raw.ndim == 0
    arr = np.atleast_1d(raw)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a scalar or a 1-D sequence, got shape {arr.shape}")
    if n is not None:
        if scalar:
            arr = np.full(n, arr[0])
        elif arr.size != n:
            raise ValueError(f"{name} must have {n} entries (one per cylinder), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return [float(v) for v in arr]


def check_limits(v_min: Sequence[float], v_max: Sequence[float],
                 a_min: Sequence[float], a_max: Sequence[float]) -> None:
    """Raise ValueError unless v_min < 0 < v_max and a_min < 0 < a_max entry-wise (finite)."""
    for i, (vl, vh, al, ah) in enumerate(zip(v_min, v_max, a_min, a_max)):
        if not (vl < 0.0 < vh):
            raise ValueError(f"cylinder {i}: need v_min < 0 < v_max [m/s], got v_min={vl}, v_max={vh}")
        if not (al < 0.0 < ah):
            raise ValueError(f"cylinder {i}: need a_min < 0 < a_max [m/s²], got a_min={al}, a_max={ah}")


def acceleration_box(period: float, velocity: float, v_min: float, v_max: float,
                     a_min: float, a_max: float) -> tuple[float, float]:
    """Admissible ẍ_p for one step: [max(a_min,(v_min−ẋ)/T), min(a_max,(v_max−ẋ)/T)], accel first.

    Parameters: period T [s], velocity ẋ_p(i) [m/s], bounds [m/s], [m/s²].
    Returns (lo, hi) [m/s²] with a_min ≤ lo ≤ hi ≤ a_max.  When the velocity is outside its bounds by
    more than T·|a| the interval collapses to the braking acceleration bound (policy, see module doc).
    """
    lo = (v_min - velocity) / period
    hi = (v_max - velocity) / period
    if lo < a_min:
        lo = a_min
    elif lo > a_max:
        lo = a_max
    if hi > a_max:
        hi = a_max
    elif hi < a_min:
        hi = a_min
    return lo, hi


def desired_acceleration(period: float, error: float, error_rate: float, reference_acceleration: float,
                         a_min: float, a_max: float) -> float:
    """Unsaturated acceleration ẍ_p = ẍ_d − U σ of the (generalised) discrete nonlinear filter.

    Parameters
    ----------
    period : float
        Sample time T [s].
    error, error_rate : float
        y = x_p − x_d [m] and ẏ = ẋ_p − ẋ_d [m/s] at tick i.
    reference_acceleration : float
        ẍ_d(i) [m/s²].
    a_min, a_max : float
        Acceleration bounds [m/s²]; the braking-side one (relative to ẍ_d) normalises W.

    Returns
    -------
    float
        ẍ_d − U σ [m/s²] (before saturation; see :func:`acceleration_box`).
    """
    T = period
    zeta = error + 0.5 * T * error_rate          # = T² U z  (W-normalised position, in metres)
    if zeta == 0.0:                               # sgn(0) = 0 -> m = 1, σ = ż
        return reference_acceleration - error_rate / T
    if zeta > 0.0:
        sign = 1.0
        brake = a_max - reference_acceleration
    else:
        sign = -1.0
        brake = reference_acceleration - a_min
    floor_ = BRAKE_FLOOR_FRACTION * (a_max - a_min)
    if brake < floor_:
        brake = floor_
    tu = T * brake
    z_abs = abs(zeta) / (T * tu)                  # |z|
    zdot = error_rate / tu                        # ż
    m = math.floor(0.5 * (1.0 + math.sqrt(1.0 + 8.0 * z_abs)))
    # guard floor() against rounding at the vertices |z| = j(j−1)/2 (the law is continuous there)
    if m * (m - 1) * 0.5 > z_abs:
        m -= 1
    elif m * (m + 1) * 0.5 <= z_abs:
        m += 1
    sigma = zdot + sign * (z_abs / m + 0.5 * (m - 1))
    return reference_acceleration - brake * sigma


def filter_acceleration(period: float, position: float, velocity: float, target: float,
                        target_velocity: float, target_acceleration: float, v_min: float, v_max: float,
                        a_min: float, a_max: float) -> tuple[float, float, float]:
    """One step of the law for one axis: returns (ẍ_p(i), lo, hi) [m/s²], lo ≤ ẍ_p ≤ hi the box."""
    lo, hi = acceleration_box(period, velocity, v_min, v_max, a_min, a_max)
    acc = desired_acceleration(period, position - target, velocity - target_velocity,
                               target_acceleration, a_min, a_max)
    if acc < lo:
        acc = lo
    elif acc > hi:
        acc = hi
    return acc, lo, hi
