"""Compiled (numba) per-axis step of the nonlinear-filter planner: the same arithmetic as the Python law.

:meth:`ehm.planning.nonlinear_filter.NonlinearFilterPlanner.step_values` holds the law inlined in plain
Python floats; that code is the reference (the property tests against N_min, T*, the LP minimum and
ruckig run on both backends). :func:`filter_step` is its line-by-line transcription for independent axes
(no pump-flow coupling, not synchronised): same operations in the same order, no ``fastmath``, so the
same bits (tests/unit/test_planner_backends.py). It is what makes the 3-axis cycle cost comparable to
ruckig's (scripts/bench_planner.py).
"""

from __future__ import annotations

import math

from ehm.jit import import_numba, njit

#: Largest |z| handled here: m ≈ √(2|z|) and m(m+1) stay far inside int64.
MAX_NORMALISED_DISTANCE = 1e18
#: Rows of the work array (10, n): planned position [m] and velocity [m/s] (advanced in place); v_min,
#: v_max [m/s], a_min, a_max [m/s²] and the braking-authority floor [m/s²]; the outputs: new position,
#: new velocity, acceleration held over the step.
W_POS, W_VEL, W_VMIN, W_VMAX, W_AMIN, W_AMAX, W_FLOOR, W_OUT_POS, W_OUT_VEL, W_OUT_ACC = range(10)
WORK_ROWS = 10


def _towards(dist, brake, floor_, yd, adi, T, sign):
    """ẍ_p before the box for a W-normalised distance ``dist`` = |y + T ẏ/2| > 0 still to travel, braking
    authority ``brake`` (floored) and sign +1 (z > 0) / −1 (z < 0); NaN if |z| exceeds
    :data:`MAX_NORMALISED_DISTANCE`. (``x + sign·q`` equals ``x − q`` bit for bit when sign = −1.)"""
    if brake < floor_:
        brake = floor_
    tu = T * brake
    za = dist / (T * tu)
    if not za <= MAX_NORMALISED_DISTANCE:
        return math.nan
    m = int(0.5 * (1.0 + math.sqrt(1.0 + 8.0 * za)))
    if m * (m - 1) * 0.5 > za:
        m -= 1
    elif m * (m + 1) * 0.5 <= za:
        m += 1
    return adi - brake * (yd / tu + sign * (za / m + 0.5 * (m - 1)))


def filter_step(work, xd, vd, ad, T):
    """One planner period for every axis.

    Parameters
    ----------
    work : (10, n) float array
        State, limits and outputs, rows :data:`W_POS` … :data:`W_OUT_ACC`.
    xd, vd, ad : n-tuples of float
        Reference position [m], velocity [m/s], acceleration [m/s²] of the current tick.
    T : float
        Period [s].

    Returns
    -------
    bool
        False, with ``state`` unchanged, if a reference entry is not finite or a normalised distance
        exceeds :data:`MAX_NORMALISED_DISTANCE` (where the integer m would leave int64); the caller then
        runs the Python law, which raises or handles it with arbitrary-precision integers.
    """
    n = work.shape[1]
    for i in range(n):
        s = xd[i] + vd[i] + ad[i]
        if not (s - s == 0.0):
            return False
    half_t = 0.5 * T
    h = 0.5 * T * T
    for i in range(n):
        x = work[W_POS, i]
        v = work[W_VEL, i]
        xdi, vdi, adi = xd[i], vd[i], ad[i]
        vmin, vmax, amin, amax = work[W_VMIN, i], work[W_VMAX, i], work[W_AMIN, i], work[W_AMAX, i]
        floor_ = work[W_FLOOR, i]
        yd = v - vdi
        zeta = x - xdi + half_t * yd
        if zeta > 0.0:
            a = _towards(zeta, amax - adi, floor_, yd, adi, T, 1.0)
        elif zeta < 0.0:
            a = _towards(-zeta, adi - amin, floor_, yd, adi, T, -1.0)
        else:
            a = adi - yd / T
        if a != a:   # NaN from _towards: |z| out of int64 range
            return False
        lo = (vmin - v) / T
        if lo < amin:
            lo = amin
        elif lo > amax:
            lo = amax
        hi = (vmax - v) / T
        if hi > amax:
            hi = amax
        elif hi < amin:
            hi = amin
        if a < lo:
            a = lo
        elif a > hi:
            a = hi
        work[W_OUT_POS, i] = x + T * v + h * a
        work[W_OUT_VEL, i] = v + T * a
        work[W_OUT_ACC, i] = a
    for i in range(n):
        work[W_POS, i] = work[W_OUT_POS, i]
        work[W_VEL, i] = work[W_OUT_VEL, i]
    return True


_compiled = {}
_helpers_compiled = False


def _compile_helpers() -> None:
    """Replace the helpers :func:`filter_step` calls by their numba dispatchers (once, before it compiles)."""
    global _towards, _helpers_compiled
    if not _helpers_compiled:
        (_towards,) = njit(_towards)
        _helpers_compiled = True


def compiled_filter_step(n: int):
    """numba dispatcher of :func:`filter_step` for n axes, compiled for exactly
    ``(float64[:, ::1], UniTuple(float64, n) ×3, float64)``: other argument types raise TypeError at
    the call instead of compiling on the fly (the planner then runs its Python law). Built once per n;
    RuntimeError without numba."""
    fn = _compiled.get(n)
    if fn is None:
        numba = import_numba()
        t = numba.types
        ref = t.UniTuple(t.float64, n)
        sig = t.boolean(t.float64[:, ::1], ref, ref, ref, t.float64)
        _compile_helpers()
        fn = _compiled[n] = numba.njit(sig, cache=True, fastmath=False, error_model="python")(filter_step)
    return fn
