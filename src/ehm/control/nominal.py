"""Nominal ARC model from a known machine description (with optional deliberate mismatch).

Convenience for scenarios, tests and benchmarks: it turns the physical numbers of a cylinder (what a
data sheet gives) into the ``cylinders.<name>`` mapping of ``config/control/arc.yaml``. It takes plain
numbers, not a plant object, so the control layer does not depend on the plant package.
"""

from __future__ import annotations

from typing import Mapping


def arc_cylinder_mapping(*, head_area: float, rod_area: float, stroke: float, dead_volume_head: float,
                         dead_volume_rod: float, kq1: float, kq2: float, supply_pressure: float,
                         tank_pressure: float, mass: float, viscous_friction: float,
                         coulomb_friction: float, load_force: float, bulk_modulus: float,
                         leakage: float, bounds: Mapping[str, float], adaptation_rate,
                         scale: float = 1.0) -> dict:
    """Build an ``ArcCylinderModel`` mapping from physical values.

    Parameters
    ----------
    head_area, rod_area : float
        A1, A2 [m²].
    stroke : float
        Usable stroke L [m]; the rod-side volume at x = 0 is ``dead_volume_rod + rod_area·stroke``.
    dead_volume_head, dead_volume_rod : float
        Chamber + line volume where each chamber is smallest [m³].
    kq1, kq2 : float
        Valve flow gains [m³/(s·√Pa)] at full command.
    supply_pressure, tank_pressure : float
        Ps, Pr [Pa].
    mass, viscous_friction, coulomb_friction, load_force, bulk_modulus, leakage : float
        m [kg], b_v [N·s/m], b_c [N], F_dn [N], βe [Pa], C_i [m³/(s·Pa)]: define θ̂(0).
    bounds : mapping
        ``mass_min``, ``mass_max`` [kg], ``viscous_max`` [N·s/m], ``coulomb_max`` [N],
        ``load_abs_max`` [N], ``bulk_modulus_min``, ``bulk_modulus_max`` [Pa], ``leakage_max``
        [m³/(s·Pa)], optionally ``valve_gain_min`` / ``valve_gain_max`` [-] (k_v relative to the model's own
        kq; default 0.5 / 1.5) — the projection set Ω_θ (the θ bounds follow from them).
    adaptation_rate : sequence of 6 float
        Diagonal of Γ.
    scale : float
        Multiplies every *model* number (areas, volumes, kq, m, b, Fc, βe, Ci; not Ps, Pr, F_dn or the
        bounds) — e.g. 1.3 or 0.7 for a ±30 % mismatched nominal model. θ̂(0) is clipped into Ω_θ.

    Returns
    -------
    dict
        Mapping accepted by ``ehm.config.from_mapping(ArcCylinderModel, ...)``.
    """
    s = float(scale)
    m = mass * s
    kv_lo, kv_hi = float(bounds.get("valve_gain_min", 0.5)), float(bounds.get("valve_gain_max", 1.5))
    tmin = (1.0 / bounds["mass_max"], 0.0, 0.0, -bounds["load_abs_max"] / bounds["mass_min"],
            bounds["bulk_modulus_min"], 0.0, bounds["bulk_modulus_min"] * kv_lo)
    tmax = (1.0 / bounds["mass_min"], bounds["viscous_max"] / bounds["mass_min"],
            bounds["coulomb_max"] / bounds["mass_min"], bounds["load_abs_max"] / bounds["mass_min"],
            bounds["bulk_modulus_max"], bounds["bulk_modulus_max"] * bounds["leakage_max"],
            bounds["bulk_modulus_max"] * kv_hi)
    t0 = (1.0 / m, viscous_friction * s / m, coulomb_friction * s / m, load_force / m,
          bulk_modulus * s, bulk_modulus * s * leakage * s, bulk_modulus * s)   # θ7 = βe·k_v, k_v = 1
    t0 = tuple(min(max(v, lo), hi) for v, lo, hi in zip(t0, tmin, tmax))
    return {"head_area": head_area * s, "rod_area": rod_area * s,
            "head_volume_at_zero": dead_volume_head * s,
            "rod_volume_at_zero": (dead_volume_rod + rod_area * stroke) * s,
            "flow_gain_head": kq1 * s, "flow_gain_rod": kq2 * s,
            "supply_pressure": supply_pressure, "tank_pressure": tank_pressure,
            "theta_initial": list(t0), "theta_min": list(tmin), "theta_max": list(tmax),
            "adaptation_rate": list(adaptation_rate)}
