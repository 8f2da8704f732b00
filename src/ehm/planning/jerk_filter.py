r"""Third-order (jerk-limited) nonlinear-filter planner with the API of the second-order one (issue 15, item 5).

Bounds (3.1) plus jerk bounds j_min < 0 < j_max [m/s³]; the law is in :mod:`ehm.planning.jerk_law`
(largest progress that can still stop on the reference, a three-step dead-beat landing). Selectable per
scenario with ``planner.order: 3`` and ``planner.j_min`` / ``planner.j_max``.

Step convention (as :class:`~ehm.planning.nonlinear_filter.NonlinearFilterPlanner`): ``step()`` takes the
reference of tick i and returns position x_p(i+1), velocity ẋ_p(i+1) and as ``acceleration`` the mean
acceleration over [iT, (i+1)T] (ẍ_p(i) + T j/2: holding it over the step reproduces ẋ_p(i+1) exactly and
x_p(i+1) to T³|j|/12); the sampled acceleration ẍ_p(i+1) is the attribute ``acceleration``, the jerk of
the step ``jerk``. Bounds hold at every sample; between samples the acceleration is linear (inside its
bounds) and the velocity inside its bounds by the stopping invariant of the jerk box.

Pump budget: with a FlowBudget the velocity bounds are scaled once by λ = min(1, Q_max / Σ_i D_i),
D_i = max(A_head,i·v_max,i, A_rod,i·|v_min,i|) (every combination of directions stays inside the budget).
This is conservative against the second-order planner's step-by-step allocation, which cannot be done
under a jerk bound without a look-ahead: a velocity cannot be cut within one step.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ehm import jit
from ehm.planning import jerk_law as law
from ehm.planning.nonlinear_filter import _as_float_list, _as_tuple, check_limits
from ehm.signals import PlannedSample


def check_jerk_limits(j_min, j_max) -> None:
    """Raise ValueError unless j_min = −j_max < 0 entry-wise (finite).

    Symmetric only: with asymmetric jerk bounds the landing of the law did not always settle (14 of 300
    random rest-to-rest cases kept oscillating inside the landing band), with symmetric ones it arrived
    in every case tested (tests/unit/test_jerk_planner.py)."""
    for i, (jl, jh) in enumerate(zip(j_min, j_max)):
        if not (math.isfinite(jl) and math.isfinite(jh) and jl < 0.0 < jh):
            raise ValueError(f"cylinder {i}: need j_min < 0 < j_max [m/s³], got j_min={jl}, j_max={jh}")
        if jl != -jh:
            raise ValueError(f"cylinder {i}: jerk bounds must be symmetric (j_min = -j_max), got "
                             f"j_min={jl}, j_max={jh}")


class JerkFilterPlanner:
    """Online jerk-limited planner, one axis per cylinder.

    Parameters
    ----------
    period : float
        Sample time T [s] (> 0).
    v_min, v_max, a_min, a_max, j_min, j_max : float or array_like
        Bounds [m/s, m/s², m/s³], scalars (broadcast) or one per cylinder; each pair lower < 0 < upper.
    n_axes : int, optional
    flow_budget : FlowBudget, optional (see the module docstring)
    synchronised : bool
        Not supported by the third-order planner (ValueError if True).
    backend : "auto", "python" or "numba"
        The law in Python or compiled (the same bits).
    """

    def __init__(self, period: float, v_min, v_max, a_min, a_max, j_min, j_max, *,
                 n_axes: Optional[int] = None, flow_budget=None, synchronised: bool = False,
                 backend: str = "auto"):
        period = float(period)
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be a finite positive number of seconds, got {period}")
        if synchronised:
            raise ValueError("the third-order planner has no synchronised mode (use order 2)")
        self.period = period
        if n_axes is None:
            n_axes = max(np.atleast_1d(np.asarray(b, dtype=float)).size
                         for b in (v_min, v_max, a_min, a_max, j_min, j_max))
        if n_axes < 1:
            raise ValueError(f"n_axes must be >= 1, got {n_axes}")
        self.n_axes = n = int(n_axes)
        if flow_budget is not None and flow_budget.n_axes != n:
            raise ValueError(f"flow_budget has {flow_budget.n_axes} cylinders, planner has {n}")
        self.flow_budget = flow_budget
        self.synchronised = False
        self._work = np.zeros((law.WORK_ROWS, n))
        self._zero = (0.0,) * n
        self._jerk_limits = None
        self.set_limits(v_min, v_max, a_min, a_max, j_min, j_max)
        self._kfn = None
        if jit.use_compiled(backend, True, "the jerk-limited planner"):
            self._kfn = law.compiled_jerk_step(n)
        self.backend = "python" if self._kfn is None else "numba"

    @classmethod
    def from_params(cls, params, j_min, j_max) -> "JerkFilterPlanner":
        from ehm.planning.flow_budget import FlowBudget
        params.validate()
        budget = None
        if params.pump_flow_max is not None:
            budget = FlowBudget(params.pump_flow_max, params.head_area, params.rod_area)
        return cls(params.period, params.v_min, params.v_max, params.a_min, params.a_max, j_min, j_max,
                   n_axes=len(params.v_min), flow_budget=budget, synchronised=params.synchronised,
                   backend=params.backend)

    # ------------------------------------------------------------------ limits and state
    def set_limits(self, v_min=None, v_max=None, a_min=None, a_max=None, j_min=None, j_max=None) -> None:
        """Change the bounds from the next step on (None keeps a value). ValueError keeps the old ones."""
        n = self.n_axes
        cur = getattr(self, "_limits", None)
        vals = []
        for k, (name, val) in enumerate((("v_min", v_min), ("v_max", v_max), ("a_min", a_min),
                                         ("a_max", a_max))):
            if val is None:
                if cur is None:
                    raise ValueError(f"{name} is required")
                vals.append(list(cur[k]))
            else:
                vals.append(_as_float_list(val, n, name))
        jerks = []
        for k, (name, val) in enumerate((("j_min", j_min), ("j_max", j_max))):
            if val is None:
                if self._jerk_limits is None:
                    raise ValueError(f"{name} is required")
                jerks.append(list(self._jerk_limits[k]))
            else:
                jerks.append(_as_float_list(val, n, name))
        check_limits(*vals)
        check_jerk_limits(*jerks)
        self._limits = tuple(tuple(v) for v in vals)
        self._jerk_limits = tuple(tuple(v) for v in jerks)
        vlo, vhi = np.array(vals[0]), np.array(vals[1])
        fb = self.flow_budget
        if fb is not None:
            demand = sum(max(ah * vh, ar * -vl) for ah, ar, vh, vl in zip(fb.head_area, fb.rod_area, vhi, vlo))
            lam = min(1.0, fb.pump_flow_max / demand)
            vlo, vhi = vlo * lam, vhi * lam
        #: velocity bounds the law uses (the configured ones, shrunk to the pump's static share)
        self._in_force = (tuple(vlo.tolist()), tuple(vhi.tolist()), self._limits[2], self._limits[3])
        w = self._work
        w[law.R_VMIN], w[law.R_VMAX] = vlo, vhi
        w[law.R_AMIN], w[law.R_AMAX] = vals[2], vals[3]
        w[law.R_JMIN], w[law.R_JMAX] = jerks
        self._bound_arrays = [np.array(v) for v in self._in_force]
        for arr in self._bound_arrays:
            arr.flags.writeable = False

    @property
    def limits(self):
        """Bounds in force (v_min, v_max, a_min, a_max) as arrays (velocity: after the pump's share)."""
        return tuple(np.array(v) for v in self._in_force)

    @property
    def jerk_limits(self):
        """(j_min, j_max) arrays [m/s³]."""
        return tuple(np.array(v) for v in self._jerk_limits)

    def reset(self, position, velocity=0.0, acceleration=0.0) -> None:
        """Set the planned state (ValueError for non-finite values or wrong lengths)."""
        n = self.n_axes
        w = self._work
        w[law.R_POS] = _as_float_list(position, n, "position")
        w[law.R_VEL] = _as_float_list(velocity, n, "velocity")
        w[law.R_ACC] = _as_float_list(acceleration, n, "acceleration")

    @property
    def position(self) -> np.ndarray:
        return self._work[law.R_POS].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self._work[law.R_VEL].copy()

    @property
    def acceleration(self) -> np.ndarray:
        """Sampled acceleration ẍ_p at the current tick [m/s²]."""
        return self._work[law.R_ACC].copy()

    @property
    def jerk(self) -> np.ndarray:
        """Jerk of the last step [m/s³]."""
        return self._work[law.R_OUT_JERK].copy()

    # ------------------------------------------------------------------ the step
    def _ref(self, value, name):
        tp = type(value)
        if tp is float or tp is int:
            f = float(value)
            if f == 0.0:
                return self._zero
            return (f,) * self.n_axes
        if tp is tuple and len(value) == self.n_axes:
            return value
        return tuple(_as_float_list(_as_tuple(value), self.n_axes, name))

    def _advance(self, target, target_velocity, target_acceleration) -> None:
        xd = self._ref(target, "target")
        vd = self._ref(target_velocity, "target_velocity")
        ad = self._ref(target_acceleration, "target_acceleration")
        fn = self._kfn if self._kfn is not None else law.jerk_step
        if not fn(self._work, xd, vd, ad, self.period):
            raise ValueError(f"reference must be finite, got {xd}, {vd}, {ad}")

    def step(self, target, target_velocity=0.0, target_acceleration=0.0) -> PlannedSample:
        """Advance one period; PlannedSample(x_p(i+1), ẋ_p(i+1), mean ẍ_p over the step, bounds in force).
        ValueError for a non-finite or wrongly sized reference."""
        self._advance(target, target_velocity, target_acceleration)
        w = self._work
        sample = object.__new__(PlannedSample)
        d = sample.__dict__
        d["position"] = w[law.R_OUT_POS].copy()
        d["velocity"] = w[law.R_OUT_VEL].copy()
        d["acceleration"] = w[law.R_OUT_MEAN_ACC].copy()
        d["velocity_min"], d["velocity_max"], d["acceleration_min"], d["acceleration_max"] = self._bound_arrays
        return sample

    def step_values(self, target, target_velocity=0.0, target_acceleration=0.0):
        """As :meth:`step` with plain sequences (position, velocity, mean acceleration, v_lo, v_hi, a_lo, a_hi)."""
        self._advance(target, target_velocity, target_acceleration)
        w = self._work
        lim = self._in_force
        return (w[law.R_OUT_POS].tolist(), w[law.R_OUT_VEL].tolist(), w[law.R_OUT_MEAN_ACC].tolist(),
                lim[0], lim[1], lim[2], lim[3])
