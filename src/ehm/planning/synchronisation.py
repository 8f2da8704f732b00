r"""Synchronised multi-axis set-point moves: straight lines in cylinder space.

A move from the planned position p0 to the target p1 is planned as one scalar path coordinate
s ∈ [0, L], L = ‖p1 − p0‖, with x = p0 + u s, u = (p1 − p0)/L.  The scalar is planned by the same
discrete law (:func:`ehm.planning.nonlinear_filter.filter_acceleration`) under bounds that are the
per-axis bounds mapped onto the line:

    ṡ ≤ min_i v_i(dir)/|u_i|,   s̈ bounds likewise,   and with a pump  ṡ ≤ Q_max / Σ_i A_i(dir)|u_i|,

so every axis respects its own (time-varying) bounds, all arrive on the same sample (the slowest
axis sets the time, the others' bounds are scaled by |u_i|/|u_slowest|), and the path is exactly
straight.  The mapped bounds are recomputed every step, so set_limits() works during a move.

A new target while moving: if the velocity is parallel to the new displacement (e.g. re-targeting
along the same line, or at rest) the move continues from the current state on the new line.
Otherwise the current motion is first braked to rest along its own line (fastest admissible
deceleration), then the new straight move starts — the path is a polyline of straight segments.
Reference velocity/acceleration are not used in this mode (set-point semantics).
"""

from __future__ import annotations

import math

from ehm.planning.filter_law import filter_acceleration

#: Relative tolerance for "velocity parallel to the displacement" when re-targeting.
PARALLEL_TOLERANCE = 1e-9


def _mapped_bounds(u, lo_i, hi_i):
    """Bounds of the scalar s̈ (or ṡ) from per-axis bounds lo_i ≤ u_i·q ≤ hi_i (lo_i < 0 < hi_i)."""
    lo, hi = -math.inf, math.inf
    for ui, l, h in zip(u, lo_i, hi_i):
        if ui > 0.0:
            lo, hi = max(lo, l / ui), min(hi, h / ui)
        elif ui < 0.0:
            lo, hi = max(lo, h / ui), min(hi, l / ui)
    return lo, hi


class StraightLineMove:
    """State of the synchronised mode for n axes (used by NonlinearFilterPlanner)."""

    def __init__(self, n_axes: int):
        self.n_axes = n_axes
        self._origin = [0.0] * n_axes
        self._dir = [0.0] * n_axes
        self._length = 0.0
        self._s = 0.0
        self._sdot = 0.0
        self._target = None
        self._braking = False

    def reset(self, position, velocity):
        """Start from a measured state: a zero-length line, velocity kept for the next move."""
        speed = math.sqrt(sum(v * v for v in velocity))
        self._origin = list(position)
        self._target = None
        self._length = 0.0
        self._s = 0.0
        if speed > 0.0:
            self._dir = [v / speed for v in velocity]
            self._sdot = speed
        else:
            self._dir = [0.0] * self.n_axes
            self._sdot = 0.0
        self._braking = False

    def _start_line(self, position, velocity, target):
        d = [t - p for t, p in zip(target, position)]
        length = math.sqrt(sum(x * x for x in d))
        speed = math.sqrt(sum(v * v for v in velocity))
        if length == 0.0:
            if speed == 0.0:
                self._origin, self._dir, self._length, self._s, self._sdot = list(position), [0.0] * self.n_axes, 0.0, 0.0, 0.0
                return True
            return False
        u = [x / length for x in d]
        along = sum(v * ui for v, ui in zip(velocity, u))
        perp = math.sqrt(sum((v - along * ui) ** 2 for v, ui in zip(velocity, u)))
        if perp > PARALLEL_TOLERANCE * max(speed, 1.0):
            return False
        self._origin, self._dir, self._length, self._s, self._sdot = list(position), u, length, 0.0, along
        return True

    def step(self, T, target, position, velocity, v_min, v_max, a_min, a_max, flow_budget):
        """One period; returns lists (position, velocity, acceleration, v_lo, v_hi, a_lo, a_hi)."""
        if self._target is None or target != self._target:
            self._target = list(target)
            self._braking = not self._start_line(position, velocity, target)
        if self._braking and self._sdot == 0.0:
            self._braking = not self._start_line(position, velocity, self._target)
        u = self._dir
        svmin, svmax = _mapped_bounds(u, v_min, v_max)
        samin, samax = _mapped_bounds(u, a_min, a_max)
        if flow_budget is not None:
            up = sum((flow_budget.head_area[i] if ui > 0 else flow_budget.rod_area[i]) * abs(ui)
                     for i, ui in enumerate(u) if ui != 0.0)
            down = sum((flow_budget.rod_area[i] if ui > 0 else flow_budget.head_area[i]) * abs(ui)
                       for i, ui in enumerate(u) if ui != 0.0)
            if up > 0.0:
                svmax = min(svmax, flow_budget.pump_flow_max / up)
                svmin = max(svmin, -flow_budget.pump_flow_max / down)
        stopped = False
        if math.isinf(svmax):                     # zero-length line: nothing moves
            sacc = 0.0
            self._sdot = 0.0
        elif self._braking:
            # brake to rest along the current line at the fastest admissible rate
            stop = -self._sdot / T
            sacc = max(samin, stop) if self._sdot > 0.0 else min(samax, stop)
            stopped = sacc == stop
        else:
            sacc, _, _ = filter_acceleration(T, self._s, self._sdot, self._length, 0.0, 0.0,
                                             svmin, svmax, samin, samax)
        s_new = self._s + T * self._sdot + 0.5 * T * T * sacc
        sdot_new = self._sdot + T * sacc
        if self._braking and stopped:
            sdot_new = 0.0                        # exactly at rest: the next step starts the new line
        self._s, self._sdot = s_new, sdot_new
        pos = [o + ui * s_new for o, ui in zip(self._origin, u)]
        vel = [ui * sdot_new for ui in u]
        acc = [ui * sacc for ui in u]
        if math.isinf(svmax):                     # no line: report the cylinders' own bounds
            vlo, vhi, alo, ahi = list(v_min), list(v_max), list(a_min), list(a_max)
        else:
            vlo = [min(ui * svmin, ui * svmax) for ui in u]
            vhi = [max(ui * svmin, ui * svmax) for ui in u]
            alo = [min(ui * samin, ui * samax) for ui in u]
            ahi = [max(ui * samin, ui * samax) for ui in u]
        return pos, vel, acc, vlo, vhi, alo, ahi
