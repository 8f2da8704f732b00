r"""Discrete-time nonlinear-filter trajectory planner (seed paper §3, eqs 3.2–3.13).

The planner turns a reference x_d (set-points, possibly with ẋ_d, ẍ_d) into a planned trajectory
x_p that respects time-varying, possibly asymmetric bounds

    v_min ≤ ẋ_p ≤ v_max,      a_min ≤ ẍ_p ≤ a_max        (3.1),  v_min < 0 < v_max, a_min < 0 < a_max

and reaches a set-point in (discrete) minimum time without overshoot.

Plant and error coordinates (seed eqs 3.2–3.5)
----------------------------------------------
The planned state is a double integrator discretised exactly with a zero-order hold of period T:
``ẋ_p(i+1) = ẋ_p(i) + T ẍ_p(i)``, ``x_p(i+1) = x_p(i) + T ẋ_p(i) + T²/2 ẍ_p(i)``.  With
``y = x_p − x_d``, ``ẏ = ẋ_p − ẋ_d`` and ``v = ẍ_p − ẍ_d`` the error obeys the same chain (3.5) when
the reference itself holds ẍ_d over the period.

W-normalisation and the integer m (3.6–3.12)
--------------------------------------------
With ``W = U [[T², −T²/2], [0, T]]`` the error becomes ``z = (y/T + ẏ/2)/(T U)``, ``ż = ẏ/(T U)``, a
unit-step double integrator ``z⁺ = z + ż + ũ``, ``ż⁺ = ż + ũ`` (3.9, 3.10).  The seed law (Zanasi,
Guarino Lo Bianco, Tonielli 2000) is

    m = ⌊(1 + √(1 + 8|z|))/2⌋,    σ = ż + z/m + (m − 1)/2 · sgn z,    v = −U sat(σ).

m is the largest integer with m(m−1)/2 ≤ |z|; the curve σ = 0 is the discrete switching curve whose
vertices (±j(j−1)/2, ∓(j−1)) reach the origin in exactly j steps.

Generalisation used here (asymmetric, time-varying bounds)
----------------------------------------------------------
1. *Braking-side normalisation.*  The sign of z (i.e. of ``y + T ẏ/2``) tells in which direction the
   error must still travel.  U in W is the braking authority in that direction:
   ``U = ẍ_d − a_min`` when the planner must move up relative to the reference (z < 0, braking pulls
   ẍ_p to a_min) and ``U = a_max − ẍ_d`` when it must move down (z > 0).
2. *Unsaturated command.*  ``v* = −U σ``.  Derivation (checked numerically, not taken from a
   paper): braking at U from error speed w = (n + ρ)·T U towards the reference (n integer, 0 ≤ ρ < 1:
   n full steps, then one partial step) covers ``S(w) = T²U (n²/2 + nρ + ρ/2)``.  The next speed
   w⁺ is admissible iff the distance left after this step still allows that stop,
   ``T w⁺/2 + S(w⁺) ≤ |y + T ẏ/2|``.  The left side is ``T²U (n(n+1)/2 + (n+1)ρ)``, piecewise linear
   with breakpoints at the triangular numbers, so the largest admissible w⁺ is
   ``T U (|z|/m + (m − 1)/2)`` with the seed's m — and the input reaching it is exactly −U σ.
   The law is therefore "accelerate as much as possible, as long as braking at the braking-side
   bound can still stop exactly on the reference", evaluated in one step without search.
3. *Saturation by the side that acts.*  ẍ_p = ẍ_d + v* is clipped to the box that the physical bounds
   allow for the next sample, ``[max(a_min, (v_min − ẋ_p)/T), min(a_max, (v_max − ẋ_p)/T)]``.  When
   the planner accelerates towards the reference the accelerating-side bound acts (a_max for an
   upward move), when it brakes the braking-side bound acts, and the velocity bound is met exactly
   (the "clamp form"; the seed's sgn-gate plateaus below v_max and is not time-optimal).
   For symmetric bounds without an active velocity limit this is exactly ``v = −U sat(σ)``.
4. ``ẍ_p = v + ẍ_d`` (3.13) and the state is advanced with (3.2).

Measured properties (tests/unit/test_planner.py, scripts/bench_planner.py): rest-to-rest arrival
equals the discrete minimum N_min for symmetric bounds and the linear-programming discrete minimum for
asymmetric bounds in every case tried; no overshoot; bounds never exceeded.  These are test results,
not a proof.

Policies (documented safe outputs)
----------------------------------
* If the velocity lies outside the (new) velocity bounds by more than one step of acceleration —
  e.g. set_limits() shrank v_max below the current velocity — the planner brakes at the acceleration
  bound (a_min when above v_max, a_max when below v_min) until the velocity is back inside; the
  acceleration bound always has priority, so velocity returns monotonically at the fastest rate.
* If the reference acceleration itself exceeds the bounds (U ≤ 0 above), U is floored at
  ``BRAKE_FLOOR_FRACTION · (a_max − a_min)``; the output stays inside the bounds and lags.
* A non-finite or wrongly sized reference raises ValueError (nothing is propagated silently).

Step convention
---------------
``step()`` receives the reference for tick i (x_d(i), ẋ_d(i), ẍ_d(i)) while the planner holds the
state of tick i; it computes ẍ_p(i) and returns ``PlannedSample(position=x_p(i+1),
velocity=ẋ_p(i+1), acceleration=ẍ_p(i), bounds in force over [iT, (i+1)T])``.  Note that
``acceleration`` is the constant acceleration held over the step that *ends* at the returned state.
"""

from __future__ import annotations

import math
from math import sqrt
from typing import Optional, Sequence

import numpy as np

from ehm import jit
from ehm.planning.filter_law import (BRAKE_FLOOR_FRACTION, _as_float_list, acceleration_box,  # noqa: F401
                                     check_limits, desired_acceleration, filter_acceleration)
from ehm.signals import PlannedSample

_new_sample = object.__new__
_array = np.array
_f64 = np.float64


def _as_tuple(value):
    """A list or 1-D array as a tuple (the compiled step's argument type); anything else unchanged."""
    tp = type(value)
    if tp is list:
        return tuple(value)
    if tp is np.ndarray and value.ndim == 1:
        return tuple(value.tolist())
    return value


def _coerce(value, n: int, name: str) -> list[float]:
    """Fast path for lists/tuples/arrays of n finite floats or a scalar; else the checked conversion."""
    tp = type(value)
    if tp is float or tp is int:
        f = float(value)
        if f - f == 0.0:
            return [f] * n
    elif tp is list or tp is tuple or tp is np.ndarray:
        if len(value) == n and (tp is not np.ndarray or value.ndim == 1):
            try:
                out = list(map(float, value))
            except (TypeError, ValueError):
                out = None
            if out is not None:
                total = sum(out)                  # finite iff every entry is finite (|x| < 1e308)
                if total - total == 0.0:
                    return out
    return _as_float_list(value, n, name)


class NonlinearFilterPlanner:
    """Online time-optimal planner with velocity/acceleration bounds, one axis per cylinder.

    Parameters
    ----------
    period : float
        Sample time T [s] (> 0), e.g. 0.01 for the 100 Hz planning layer.
    v_min, v_max : float or array_like
        Velocity bounds [m/s], scalars (broadcast) or one entry per cylinder; v_min < 0 < v_max.
    a_min, a_max : float or array_like
        Acceleration bounds [m/s²]; a_min < 0 < a_max.
    n_axes : int, optional
        Number of cylinders when all bounds are scalars (default: inferred, 1).
    flow_budget : FlowBudget, optional
        Pump-flow coupling (see :mod:`ehm.planning.flow_budget`), applied every step.
    synchronised : bool
        If True, set-point moves of all axes follow a straight line in cylinder space and arrive
        together (see :mod:`ehm.planning.synchronisation`).
    backend : "auto", "python" or "numba"
        How independent axes are stepped: the Python law below, or its compiled transcription
        (:mod:`ehm.planning.filter_kernel`, the same bits, about 2× cheaper per cycle); "auto" compiles
        when numba imports. Coupled and synchronised planners always run the Python law ("numba" is then
        a ValueError). The choice made is in the attribute ``backend``.

    Raises
    ------
    ValueError
        For a non-positive or non-finite period, non-finite bounds, inconsistent lengths, bounds
        violating v_min < 0 < v_max, a_min < 0 < a_max, or an unknown / unavailable backend.
    RuntimeError
        backend "numba" without an importable numba.

    Notes
    -----
    The state starts at rest at the origin; call :meth:`reset` with the measured state first.
    """

    def __init__(self, period: float, v_min, v_max, a_min, a_max, *, n_axes: Optional[int] = None,
                 flow_budget=None, synchronised: bool = False, backend: str = "auto"):
        period = float(period)
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be a finite positive number of seconds, got {period}")
        self.period = period
        self._inv_t = 1.0 / period
        if n_axes is None:
            n_axes = max(np.atleast_1d(np.asarray(b, dtype=float)).size for b in (v_min, v_max, a_min, a_max))
        if n_axes < 1:
            raise ValueError(f"n_axes must be >= 1, got {n_axes}")
        self.n_axes = int(n_axes)
        self._pos = [0.0] * self.n_axes
        self._vel = [0.0] * self.n_axes
        self._zeros = [0.0] * self.n_axes
        n = self.n_axes
        self._work = np.zeros((10, n))     # the compiled step's state, limits and outputs (filter_kernel)
        self._state = self._work[0:2]      # (position, velocity)
        self._out = self._work[7:10]       # (new position, new velocity, acceleration)
        self._zero_tuple = (0.0,) * n
        self.set_limits(v_min, v_max, a_min, a_max)
        if flow_budget is not None and flow_budget.n_axes != self.n_axes:
            raise ValueError(f"flow_budget has {flow_budget.n_axes} cylinders, planner has {self.n_axes}")
        self.flow_budget = flow_budget
        self.synchronised = bool(synchronised)
        self._sync = None
        if self.synchronised:
            from ehm.planning.synchronisation import StraightLineMove
            self._sync = StraightLineMove(self.n_axes)
        self._kfn = None
        if jit.use_compiled(backend, flow_budget is None and not self.synchronised,
                            "a pump-flow-coupled or synchronised planner"):
            from ehm.planning.filter_kernel import compiled_filter_step
            self._kfn = compiled_filter_step(n)
        self.backend = "python" if self._kfn is None else "numba"

    # ------------------------------------------------------------------ construction from config
    @classmethod
    def from_params(cls, params) -> "NonlinearFilterPlanner":
        """Build a planner (with flow coupling / synchronisation as configured) from PlannerParams."""
        from ehm.planning.flow_budget import FlowBudget
        params.validate()
        budget = None
        if params.pump_flow_max is not None:
            budget = FlowBudget(params.pump_flow_max, params.head_area, params.rod_area)
        return cls(params.period, params.v_min, params.v_max, params.a_min, params.a_max,
                   n_axes=len(params.v_min), flow_budget=budget, synchronised=params.synchronised,
                   backend=params.backend)

    # ------------------------------------------------------------------ state and limits
    def set_limits(self, v_min=None, v_max=None, a_min=None, a_max=None) -> None:
        """Change the bounds used from the next step on (time-varying constraints).

        Any argument left as None keeps its current value.  Units m/s and m/s².  Raises ValueError for
        invalid values (the old limits are kept in that case).  If the velocity is outside the new
        bounds, the planner brakes at the acceleration bound (see module docstring).
        """
        n = self.n_axes
        cur = getattr(self, "_limits", None)
        vals = []
        for k, (name, val) in enumerate((("v_min", v_min), ("v_max", v_max), ("a_min", a_min), ("a_max", a_max))):
            if val is None:
                if cur is None:
                    raise ValueError(f"{name} is required")
                vals.append(list(cur[k]))
            else:
                vals.append(_as_float_list(val, n, name))
        check_limits(*vals)
        self._limits = tuple(tuple(v) for v in vals)   # immutable: returned as-is by step_values
        self._bound_arrays = [np.array(v) for v in self._limits]
        for arr in self._bound_arrays:
            arr.flags.writeable = False
        self._floors = [BRAKE_FLOOR_FRACTION * (ah - al) for al, ah in zip(vals[2], vals[3])]
        self._work[2:6] = vals
        self._work[6] = self._floors

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Current bounds (v_min, v_max, a_min, a_max) as arrays [m/s, m/s, m/s², m/s²]."""
        return tuple(np.array(v) for v in self._limits)

    def reset(self, position, velocity=0.0) -> None:
        """Set the planned state to a measured state without a jump.

        Parameters: position [m] and velocity [m/s], scalars or one entry per cylinder.
        Raises ValueError for non-finite values or wrong lengths.  The velocity may lie outside the
        bounds (the next steps then brake at the acceleration bound).
        """
        pos = _as_float_list(position, self.n_axes, "position")
        vel = _as_float_list(velocity, self.n_axes, "velocity")
        self._pos, self._vel = pos, vel
        self._state[0], self._state[1] = pos, vel
        if self._sync is not None:
            self._sync.reset(self._pos, self._vel)

    @property
    def position(self) -> np.ndarray:
        """Planned position x_p at the current tick [m]."""
        return self._state[0].copy() if self._kfn is not None else np.array(self._pos)

    @property
    def velocity(self) -> np.ndarray:
        """Planned velocity ẋ_p at the current tick [m/s]."""
        return self._state[1].copy() if self._kfn is not None else np.array(self._vel)

    # ------------------------------------------------------------------ the step
    def step(self, target, target_velocity=0.0, target_acceleration=0.0) -> PlannedSample:
        """Advance one period towards the reference of the current tick.

        Parameters
        ----------
        target : float or array_like
            x_d(i) [m], one entry per cylinder (a scalar is broadcast).
        target_velocity, target_acceleration : float or array_like
            ẋ_d(i) [m/s] and ẍ_d(i) [m/s²] (0 for a set-point).  Ignored in synchronised mode,
            which plans straight set-point-to-set-point moves.

        Returns
        -------
        PlannedSample
            position x_p(i+1) [m], velocity ẋ_p(i+1) [m/s], acceleration ẍ_p(i) [m/s²] (held over
            [iT, (i+1)T)), and the velocity/acceleration bounds in force over that step.

        Raises
        ------
        ValueError
            Non-finite reference or wrong number of entries.
        """
        # Same content as PlannedSample(*out) (1-D float64 arrays), without the generic per-field
        # conversion of __post_init__, which would dominate the per-cycle cost.  position, velocity and
        # acceleration are rows of one fresh array; while the limits are unchanged the four bound
        # arrays are shared, read-only arrays (writing to them raises instead of corrupting others).
        if self._kfn is not None and self._step_compiled(target, target_velocity, target_acceleration):
            pva = self._out.copy()
            bounds = self._bound_arrays
        else:
            out = self._step_reference(target, target_velocity, target_acceleration)
            pva = _array(out[:3], _f64)
            if out[3] is self._limits[0] and out[4] is self._limits[1] and out[5] is self._limits[2]:
                bounds = self._bound_arrays
            else:
                bounds = [_array(v, _f64) for v in out[3:]]
        sample = _new_sample(PlannedSample)
        d = sample.__dict__
        d["position"], d["velocity"], d["acceleration"] = pva[0], pva[1], pva[2]
        d["velocity_min"], d["velocity_max"], d["acceleration_min"], d["acceleration_max"] = bounds
        return sample

    def step_values(self, target, target_velocity=0.0, target_acceleration=0.0):
        """As :meth:`step` but returns plain sequences (position, velocity, acceleration, v_lo, v_hi, a_lo, a_hi).

        The fast path used by the benchmark and by callers that do not need a PlannedSample.
        """
        if self._kfn is not None and self._step_compiled(target, target_velocity, target_acceleration):
            p, v, a = self._out.tolist()
            lim = self._limits
            return p, v, a, lim[0], lim[1], lim[2], lim[3]
        return self._step_reference(target, target_velocity, target_acceleration)

    def _step_compiled(self, target, target_velocity, target_acceleration) -> bool:
        """Run the compiled law if it takes these inputs (length-n lists/tuples/1-D arrays of finite
        floats, distances in int64 range); False, with nothing changed, otherwise."""
        zero = self._zero_tuple
        tp = type(target)
        xd = target if tp is tuple else ((target,) * self.n_axes if tp is float else _as_tuple(target))
        vd = zero if (type(target_velocity) is float and target_velocity == 0.0) else _as_tuple(target_velocity)
        ad = zero if (type(target_acceleration) is float and target_acceleration == 0.0) \
            else _as_tuple(target_acceleration)
        try:
            return self._kfn(self._work, xd, vd, ad, self.period)
        except (TypeError, ValueError, OverflowError):  # not n floats (length, objects, ...): the Python law decides
            return False

    def _step_reference(self, target, target_velocity, target_acceleration):
        """The Python law (also the fallback of the compiled backend for inputs it does not take: scalars,
        bad input, extreme distances), which raises the documented errors."""
        if self._kfn is None:
            return self._step_python(target, target_velocity, target_acceleration)
        self._pos, self._vel = self._state.tolist()
        out = self._step_python(target, target_velocity, target_acceleration)
        self._state[0], self._state[1] = self._pos, self._vel
        return out

    def _step_python(self, target, target_velocity, target_acceleration):
        n = self.n_axes
        xd = _coerce(target, n, "target")
        T = self.period
        v_min, v_max, a_min, a_max = self._limits
        if self._sync is not None:
            out = self._sync.step(T, xd, self._pos, self._vel, v_min, v_max, a_min, a_max, self.flow_budget)
            self._pos, self._vel = list(out[0]), list(out[1])
            return out
        zero = self._zeros
        vd = zero if (type(target_velocity) is float and target_velocity == 0.0) \
            else _coerce(target_velocity, n, "target_velocity")
        ad = zero if (type(target_acceleration) is float and target_acceleration == 0.0) \
            else _coerce(target_acceleration, n, "target_acceleration")
        inv_t, half_t = self._inv_t, 0.5 * T
        floors = self._floors
        pos, vel = self._pos, self._vel
        h = 0.5 * T * T
        coupled = self.flow_budget is not None
        new_pos = []
        new_vel = []
        acc = []
        los = []
        his = []
        # The law of filter_acceleration(), inlined for speed (tests check both agree).
        for x, v, xdi, vdi, adi, vmin, vmax, amin, amax, floor_ in zip(
                pos, vel, xd, vd, ad, v_min, v_max, a_min, a_max, floors):
            yd = v - vdi
            zeta = x - xdi + half_t * yd
            if zeta > 0.0:
                brake = amax - adi
                if brake < floor_:
                    brake = floor_
                tu = T * brake
                za = zeta / (T * tu)
                m = int(0.5 * (1.0 + sqrt(1.0 + 8.0 * za)))
                if m * (m - 1) * 0.5 > za:
                    m -= 1
                elif m * (m + 1) * 0.5 <= za:
                    m += 1
                a = adi - brake * (yd / tu + (za / m + 0.5 * (m - 1)))
            elif zeta < 0.0:
                brake = adi - amin
                if brake < floor_:
                    brake = floor_
                tu = T * brake
                za = -zeta / (T * tu)
                m = int(0.5 * (1.0 + sqrt(1.0 + 8.0 * za)))
                if m * (m - 1) * 0.5 > za:
                    m -= 1
                elif m * (m + 1) * 0.5 <= za:
                    m += 1
                a = adi - brake * (yd / tu - (za / m + 0.5 * (m - 1)))
            else:
                a = adi - yd / T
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
            acc.append(a)
            if coupled:
                los.append(lo)
                his.append(hi)
            new_pos.append(x + T * v + h * a)
            new_vel.append(v + T * a)
        vlo, vhi = v_min, v_max
        if coupled:
            want = [vel[i] + T * acc[i] for i in range(n)]
            reach_lo = [vel[i] + T * los[i] for i in range(n)]
            reach_hi = [vel[i] + T * his[i] for i in range(n)]
            new_v, active = self.flow_budget.allocate(want, reach_lo, reach_hi)
            if active:
                vlo, vhi = list(v_min), list(v_max)
                for i in range(n):
                    acc[i] = (new_v[i] - vel[i]) * inv_t
                    # bounds in force over the step: the flow share granted for its end, inside the
                    # cylinder's own bounds, widened to the start velocity when the share shrank below it
                    # (the velocity then falls linearly to the new share over the step: braking policy)
                    vlo[i] = max(v_min[i], min(0.0, new_v[i], vel[i]))
                    vhi[i] = min(v_max[i], max(0.0, new_v[i], vel[i]))
            new_pos = [p + T * v + h * a for p, v, a in zip(pos, vel, acc)]
            new_vel = [v + T * a for v, a in zip(vel, acc)]
        self._pos, self._vel = new_pos, new_vel
        return new_pos, new_vel, acc, vlo, vhi, a_min, a_max
