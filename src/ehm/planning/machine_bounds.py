r"""Bounds of the planned motion derived from the machine (issue 15, item 1): the formulas, pure functions.

All quantities SI, per cylinder i, "extending" = ẋ > 0.

Velocity from the valve sections (rated flow over the metered area)
-------------------------------------------------------------------
A compensated section delivers at most its rated meter-in flow at full spool: Q_head,i (P→A) into the
head side when extending, Q_rod,i (P→B) into the rod side when retracting. The area that flow meters is
the one it fills, so

    v_max,i = Q_head,i / A_head,i,        v_min,i = −Q_rod,i / A_rod,i                                (1)

(boom 80/45 mm, 5.0e-4 / 3.5e-4 m³/s: v_max = 5.0e-4 / 5.0265e-3 = 0.0995 m/s,
v_min = −3.5e-4 / 3.4361e-3 = −0.1019 m/s). The pump's flow Q_p is shared by all sections: that is the
coupled budget Σ_i A_i(dir)·|ẋ_i| ≤ Q_p of :mod:`ehm.planning.flow_budget`, applied by the planner each
step; it is not folded into (1).

Acceleration from the force margin
----------------------------------
The meter-in chamber can be pressurised at most to p_avail = min(p_pump,max, p_relief) − Δp_c (the pump
cut-off or the port relief, less the compensator's drop, which the edge needs to keep the flow). With the
measured load pressure p_head,i (p_rod,i) of that chamber the force still available to accelerate is
(p_avail − p_head,i)·A_head,i extending and (p_avail − p_rod,i)·A_rod,i retracting. Divided by the mass
the cylinder moves, m_i = M_ii(q) / r_i² (the joint-space inertia M_ii reflected through the lever
r_i = ∂x_i/∂q_i [m/rad]; coupling to the other joints is left to the margin),

    a_max,i = (p_avail − p_head,i)·A_head,i / m_i,     a_min,i = −(p_avail − p_rod,i)·A_rod,i / m_i     (2)

A margin ≤ 0 (the chamber already at p_avail) leaves only ``floor`` (a small positive authority kept so
that a_min < 0 < a_max stays true; the planner then moves that way at most at ``floor``).

Acceleration from stability (tipping margin)
--------------------------------------------
The tipping moment about the front axle is M = M_s(q, q̇) + Σ_j c_j(q)·q̈_j (d'Alembert terms are linear
in q̈). With q̈_j ≈ ẍ_j / r_j the sensitivity to the cylinder accelerations is k_j = c_j / r_j [N·m per
m/s²]. With the measured moment M and a reserve M_d ≥ 0 kept from the accelerations, the margin
μ = −M − M_d is split equally between the n cylinders, and the direction in which ẍ_i raises M is
bounded (the constrained planner uses M_d = 0: its governor keeps the static reserve M_r, which is then
what braking, which raises M when it decelerates a load moving out, may spend):

    k_i > 0:  a_max,i ≤ (μ/n) / k_i,       k_i < 0:  a_min,i ≥ −(μ/n) / |k_i|                           (3)

(μ ≤ 0 gives ``floor`` on that side). The static part (reaching too far out) is not an acceleration
bound: :class:`ehm.planning.constrained.TippingGovernor` keeps the governed reference inside the set
where the static moment leaves the reserve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


def _vec(name: str, value, n: int | None = None, positive: bool = False) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if arr.ndim != 1 or (n is not None and arr.size != n):
        raise ValueError(f"{name} must have {n} entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if positive and not np.all(arr > 0.0):
        raise ValueError(f"{name} must be > 0, got {arr.tolist()}")
    return arr


def section_velocity_bounds(flow_head: Sequence[float], flow_rod: Sequence[float],
                            head_area: Sequence[float], rod_area: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (1): (v_min, v_max) [m/s] from the rated meter-in flows [m³/s] and the areas [m²] they fill."""
    qh = _vec("flow_head", flow_head, positive=True)
    n = qh.size
    qr = _vec("flow_rod", flow_rod, n, positive=True)
    ah = _vec("head_area", head_area, n, positive=True)
    ar = _vec("rod_area", rod_area, n, positive=True)
    return -qr / ar, qh / ah


def available_pressure(pump_max_pressure: float, relief_pressure: float, compensator_drop: float) -> float:
    """p_avail = min(p_pump,max, p_relief) − Δp_c [Pa] (eq. 2's reference pressure)."""
    for name, v in (("pump_max_pressure", pump_max_pressure), ("relief_pressure", relief_pressure),
                    ("compensator_drop", compensator_drop)):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"{name} must be finite and > 0 [Pa], got {v}")
    p = min(pump_max_pressure, relief_pressure) - compensator_drop
    if not p > 0.0:
        raise ValueError(f"compensator_drop {compensator_drop} Pa leaves no pressure below "
                         f"min(pump, relief) = {min(pump_max_pressure, relief_pressure)} Pa")
    return p


def force_margin_acceleration_bounds(p_avail: float, head_pressure, rod_pressure, head_area, rod_area,
                                     moved_mass, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (2): (a_min, a_max) [m/s²] from the available pressure p_avail [Pa], the measured chamber
    pressures [Pa], the areas [m²] and the moved masses m_i [kg]; each side at least ``floor`` [m/s²]."""
    ph = _vec("head_pressure", head_pressure)
    n = ph.size
    pr = _vec("rod_pressure", rod_pressure, n)
    ah = _vec("head_area", head_area, n, positive=True)
    ar = _vec("rod_area", rod_area, n, positive=True)
    m = _vec("moved_mass", moved_mass, n, positive=True)
    if not (math.isfinite(floor) and floor > 0.0):
        raise ValueError(f"floor must be finite and > 0 [m/s²], got {floor}")
    a_max = np.maximum((p_avail - ph) * ah / m, floor)
    a_min = -np.maximum((p_avail - pr) * ar / m, floor)
    return a_min, a_max


def tipping_acceleration_bounds(tipping_moment: float, reserve: float, sensitivity,
                                floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (3): (a_min, a_max) [m/s²] from the measured tipping moment M [N·m] (positive = forward),
    the required reserve M_r ≥ 0 [N·m] and the sensitivities k_i [N·m/(m/s²)]; +inf / −inf where an
    acceleration does not raise M; the bounded side at least ``floor``."""
    k = _vec("sensitivity", sensitivity)
    if not math.isfinite(tipping_moment):
        raise ValueError(f"tipping_moment must be finite [N m], got {tipping_moment}")
    if not (math.isfinite(reserve) and reserve >= 0.0):
        raise ValueError(f"reserve must be finite and >= 0 [N m], got {reserve}")
    share = (-tipping_moment - reserve) / k.size
    a_max = np.full(k.size, math.inf)
    a_min = np.full(k.size, -math.inf)
    for i, ki in enumerate(k):
        if ki > 0.0:
            a_max[i] = max(share / ki, floor)
        elif ki < 0.0:
            a_min[i] = -max(share / -ki, floor)
    return a_min, a_max


@dataclass(frozen=True)
class Envelope:
    """Bounds for one planner step [m/s, m/s, m/s², m/s²], v_min < 0 < v_max, a_min < 0 < a_max."""

    v_min: tuple[float, ...]
    v_max: tuple[float, ...]
    a_min: tuple[float, ...]
    a_max: tuple[float, ...]

    def tighter(self, other: "Envelope") -> "Envelope":
        """Entry-wise the tighter of the two envelopes."""
        return Envelope(tuple(max(a, b) for a, b in zip(self.v_min, other.v_min)),
                        tuple(min(a, b) for a, b in zip(self.v_max, other.v_max)),
                        tuple(max(a, b) for a, b in zip(self.a_min, other.a_min)),
                        tuple(min(a, b) for a, b in zip(self.a_max, other.a_max)))

    def scaled_speed(self, scale: Sequence[float]) -> "Envelope":
        """The velocity bounds multiplied by ``scale`` (each in (0, 1])."""
        return Envelope(tuple(v * s for v, s in zip(self.v_min, scale)),
                        tuple(v * s for v, s in zip(self.v_max, scale)), self.a_min, self.a_max)
