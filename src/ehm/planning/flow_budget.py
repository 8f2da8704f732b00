r"""Pump-flow coupling of several cylinders fed by one pump (beyond the seed paper).

The seed names "multiple interacting constraints" as the open problem.  Here the interaction is the
pump: cylinders i = 1..n share one pump of maximum flow Q_max [m³/s].  A cylinder extending at ẋ > 0
draws ``A_head · ẋ``, one retracting draws ``A_rod · |ẋ|``, so the flow demand

    f_i(ẋ_i) = A_head,i · max(ẋ_i, 0) + A_rod,i · max(−ẋ_i, 0)

is convex and piecewise linear, and the budget is ``Σ_i f_i(ẋ_i) ≤ Q_max``.

Allocation (every planner step)
-------------------------------
Each axis first plans independently; its next velocity w_i is its *demand* q_i = f_i(w_i).
* If Σ q_i ≤ Q_max nothing changes (the result equals independent per-axis planning).
* Otherwise the budget is shared in proportion to demand: every axis is granted the flow share
  λ q_i with λ = Q_max / Σ q_i, i.e. its velocity bound for this step becomes λ w_i (direction of its
  demand; 0 the other way).  An axis that cannot slow down to its share within one step (its
  acceleration bound) keeps the slowest velocity it can reach; its flow is taken from the budget and
  λ is recomputed for the others (at most n rounds).

Because keeping the current velocity is always reachable (a_min < 0 < a_max) and f is convex, the
budget, once met, is met at every later sample, and between samples (the velocity is linear in time
within a step).  If a reset() puts the state above the budget, the allocation returns the minimum
reachable flow each step (flow decreasing as fast as the acceleration bounds allow) until it is met.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


class FlowBudget:
    """Shared pump-flow limit Σ A_i(direction)·|ẋ_i| ≤ Q_max.

    Parameters
    ----------
    pump_flow_max : float
        Q_max [m³/s], > 0.
    head_area, rod_area : sequence of float
        Piston (head-side) and annulus (rod-side) areas per cylinder [m²], > 0.

    Raises
    ------
    ValueError
        For non-finite or non-positive values, or different lengths.
    """

    def __init__(self, pump_flow_max: float, head_area: Sequence[float], rod_area: Sequence[float]):
        q = float(pump_flow_max)
        if not (math.isfinite(q) and q > 0.0):
            raise ValueError(f"pump_flow_max must be finite and > 0 [m³/s], got {pump_flow_max}")
        ha = [float(a) for a in np.atleast_1d(np.asarray(head_area, dtype=float))]
        ra = [float(a) for a in np.atleast_1d(np.asarray(rod_area, dtype=float))]
        if len(ha) != len(ra):
            raise ValueError(f"head_area has {len(ha)} entries but rod_area has {len(ra)}")
        for name, arr in (("head_area", ha), ("rod_area", ra)):
            for i, a in enumerate(arr):
                if not (math.isfinite(a) and a > 0.0):
                    raise ValueError(f"{name}[{i}] must be finite and > 0 [m²], got {a}")
        self.pump_flow_max = q
        self.head_area = ha
        self.rod_area = ra
        self.n_axes = len(ha)

    def flow(self, velocity: Sequence[float]) -> float:
        """Total pump flow Σ f_i(ẋ_i) [m³/s] drawn at velocities ẋ [m/s]."""
        return sum(self._f(i, v) for i, v in enumerate(velocity))

    def _f(self, i: int, v: float) -> float:
        return self.head_area[i] * v if v > 0.0 else -self.rod_area[i] * v

    def allocate(self, desired: Sequence[float], reach_lo: Sequence[float],
                 reach_hi: Sequence[float]) -> tuple[list[float], bool]:
        """Share the pump flow among the axes for one step.

        Parameters
        ----------
        desired : sequence of float
            Next velocities w_i [m/s] the independent planners want (inside [reach_lo, reach_hi]).
        reach_lo, reach_hi : sequence of float
            Velocities [m/s] reachable in one step (acceleration and velocity bounds).

        Returns
        -------
        (velocities, active)
            Next velocities [m/s] with Σ f_i ≤ Q_max whenever reachable, and whether the budget had
            to scale anything (False: ``velocities == desired``).
        """
        n = self.n_axes
        demand = [self._f(i, desired[i]) for i in range(n)]
        total = sum(demand)
        if total <= self.pump_flow_max:
            return list(desired), False
        result = list(desired)
        free = [i for i in range(n) if demand[i] > 0.0]
        budget = self.pump_flow_max
        while True:
            d_free = sum(demand[i] for i in free)
            lam = budget / d_free if d_free > 0.0 else 1.0
            lam = min(max(lam, 0.0), 1.0)
            fixed = []
            for i in free:
                share = lam * desired[i]
                c = min(max(share, reach_lo[i]), reach_hi[i])
                if c != share:
                    fixed.append((i, c))
            if not fixed:
                for i in free:
                    result[i] = lam * desired[i]
                return result, True
            for i, c in fixed:
                result[i] = c
                budget -= self._f(i, c)
                free.remove(i)
