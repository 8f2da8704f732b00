"""Proportional 4/3 valve elements: regularised orifice law, spool overlap and spool dynamics parameters.

The turbulent orifice law Q = k·x·√Δp is singular in its slope at Δp = 0, which makes an explicit
integrator stiff (and the Jacobian of an implicit one unbounded). :func:`signed_sqrt` keeps the exact
sign(Δp)·√|Δp| for |Δp| ≥ δ and replaces it inside the band by the odd cubic
``(Δp/√δ)·(5 − (Δp/δ)²)/4``, which matches value and slope at ±δ (C¹, monotone, slope 1.25/√δ at 0;
Chrono uses a 2 bar linear band for the same purpose). Rated flows (Δp ≫ δ) are therefore exact. All functions take and return plain Python floats (they run inside the integrator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def signed_sqrt(dp: float, delta: float) -> float:
    """Smooth signed square root of a pressure drop.

    Parameters
    ----------
    dp : float
        Pressure drop across the orifice [Pa] (positive = flow in the nominal direction).
    delta : float
        Regularisation pressure δ [Pa] (> 0); below it the law is approximately linear.

    Returns
    -------
    float
        sign(dp)·√|dp| [√Pa] for |dp| ≥ δ; the C¹ cubic ``(dp/√δ)·(5 − (dp/δ)²)/4`` inside the band.
    """
    if dp >= delta:
        return math.sqrt(dp)
    if dp <= -delta:
        return -math.sqrt(-dp)
    r = dp / delta
    return dp / math.sqrt(delta) * (5.0 - r * r) * 0.25


def effective_opening(xv: float, overlap: float) -> float:
    """Normalised metering opening of a spool with symmetric overlap (deadband).

    Parameters
    ----------
    xv : float
        Normalised spool position in [-1, 1] (positive = P→A, B→T, extends the cylinder).
    overlap : float
        Overlap as a fraction of full travel in [0, 1); 0 is a critical-centre spool.

    Returns
    -------
    float
        ``sign(xv)·max(|xv| − overlap, 0)/(1 − overlap)``, so full travel still gives full opening
        (the flow gains keep their meaning "flow at u = 1").
    """
    if overlap <= 0.0:
        return xv
    if xv > overlap:
        return (xv - overlap) / (1.0 - overlap)
    if xv < -overlap:
        return (xv + overlap) / (1.0 - overlap)
    return 0.0


@dataclass(frozen=True)
class SpoolDynamicsParams:
    """Second-order spool dynamics ẍv = ω²(u − xv) − 2ζω·ẋv with command saturation.

    enabled: if false the spool follows the (saturated) command instantly, xv = u.
    natural_frequency: ω [rad/s] (> 0). damping: ζ [-] (> 0).
    saturation: |u| is clipped to this value [-] in (0, 1] before it drives the spool; the spool
    position used for metering is additionally limited to the mechanical travel [-1, 1].
    """

    enabled: bool = True
    natural_frequency: float = 120.0
    damping: float = 0.7
    saturation: float = 1.0

    def validate(self) -> None:
        if not self.natural_frequency > 0:
            raise ValueError(f"natural_frequency must be > 0 rad/s, got {self.natural_frequency}")
        if not self.damping > 0:
            raise ValueError(f"damping must be > 0, got {self.damping}")
        if not 0 < self.saturation <= 1:
            raise ValueError(f"saturation must be in (0, 1], got {self.saturation}")

    def __post_init__(self):
        self.validate()


def flow_gain_from_rating(rated_flow: float, rated_drop_per_edge: float) -> float:
    """Flow gain k [m³/(s·√Pa)] of one metering edge from a data-sheet rating.

    Parameters
    ----------
    rated_flow : float
        Flow at full opening [m³/s] (> 0).
    rated_drop_per_edge : float
        Pressure drop across that edge at the rated flow [Pa] (> 0), e.g. 5 bar for a
        proportional valve rated at 10 bar total.

    Returns
    -------
    float
        ``rated_flow / √rated_drop_per_edge``.

    Raises
    ------
    ValueError
        For non-positive or non-finite inputs.
    """
    if not (math.isfinite(rated_flow) and math.isfinite(rated_drop_per_edge)):
        raise ValueError("rated flow and pressure drop must be finite")
    if rated_flow <= 0 or rated_drop_per_edge <= 0:
        raise ValueError(f"rated flow ({rated_flow}) and drop ({rated_drop_per_edge}) must be > 0")
    return rated_flow / math.sqrt(rated_drop_per_edge)
