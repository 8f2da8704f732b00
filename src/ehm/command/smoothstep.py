"""The 7th-order smooth step s(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ and its derivatives.

s rises from s(0) = 0 to s(1) = 1 with its first three derivatives zero at both ends, so a rest-to-rest
move built from it is C³ (what the ARC backstepping needs, research note arc.md). Its peak slope is
s'(1/2) = 35/16, so a move of length D in time T has peak velocity 35·D/(16·T).
"""

from __future__ import annotations

import numpy as np

#: Peak slope max s'(τ) = s'(1/2) of the 7th-order smooth step [-].
PEAK_SLOPE = 35.0 / 16.0

# Coefficients of s and its derivatives, highest power first (for np.polyval).
_COEFFS = (
    np.array([-20.0, 70.0, -84.0, 35.0, 0.0, 0.0, 0.0, 0.0]),
    np.array([-140.0, 420.0, -420.0, 140.0, 0.0, 0.0, 0.0]),
    np.array([-840.0, 2100.0, -1680.0, 420.0, 0.0, 0.0]),
    np.array([-4200.0, 8400.0, -5040.0, 840.0, 0.0]),
)


def smoothstep7(tau, order: int = 0):
    """Evaluate the ``order``-th derivative (0..3) of the 7th-order smooth step at ``tau``.

    Parameters
    ----------
    tau : float or array_like
        Normalised time [-]; values are clipped to [0, 1] (s = 0 before, 1 after, derivatives 0).
    order : int
        0 for s, 1 for ds/dτ, 2 for d²s/dτ², 3 for d³s/dτ³.

    Returns
    -------
    float or ndarray
        Same shape as ``tau``.

    Raises
    ------
    ValueError
        If ``order`` is not 0..3.
    """
    if order not in (0, 1, 2, 3):
        raise ValueError(f"order must be 0, 1, 2 or 3, got {order!r}")
    t = np.asarray(tau, dtype=float)
    inside = (t > 0.0) & (t < 1.0)
    u = np.clip(t, 0.0, 1.0)
    # Evaluate on the half nearer 0 and use the symmetry s(τ) = 1 − s(1 − τ) (so s^(k)(τ) =
    # (−1)^(k+1)·s^(k)(1 − τ) for k >= 1): full relative precision near both ends, exact symmetry,
    # and s stays monotone and within [0, 1] in floating point.
    upper = u > 0.5
    v = np.polyval(_COEFFS[order], np.where(upper, 1.0 - u, u))
    if order == 0:
        out = np.where(t >= 1.0, 1.0, np.where(inside, np.where(upper, 1.0 - v, v), 0.0))
    else:
        sign = 1.0 if order % 2 == 1 else -1.0
        out = np.where(inside, np.where(upper, sign * v, v), 0.0)
    return float(out) if out.ndim == 0 else out
