"""The hydraulic cylinder's chambers and end stops, shared by both plants (seed eqs 4.1–4.4).

:class:`ehm.plant.cylinder.ValveControlledCylinder` and :class:`ehm.plant.load_sensing.LoadSensingCircuit`
differ in how the valve meters the flows q1, q2; what the flows do to a single-rod cylinder is the same
and is written once here, in plain floats (both right-hand sides call it at every stage).
"""

from __future__ import annotations


def end_stop_force(x: float, xd: float, stroke: float, stiffness: float, damping: float) -> float:
    """Force [N] of the stiff spring-damper end stops at rod position x [m] (0…stroke) and velocity
    xd [m/s]: pushing back in (> 0 below 0, < 0 beyond the stroke), never pulling; 0 inside."""
    if x < 0.0:
        fs = -stiffness * x - damping * xd
        return fs if fs > 0.0 else 0.0
    if x > stroke:
        fs = -stiffness * (x - stroke) - damping * xd
        return fs if fs < 0.0 else 0.0
    return 0.0


def chamber_pressure_rates(p1: float, p2: float, x: float, xd: float, q1: float, q2: float,
                           A1: float, A2: float, stroke: float, V01: float, V02: float, leakage: float,
                           beta: float, limits: bool, p_min: float, p_max: float, p_crack: float,
                           k_relief: float) -> tuple[float, float]:
    """(ṗ_head, ṗ_rod) [Pa/s] of the two chambers.

    p1, p2: head/rod pressures [Pa]; x, xd: rod position [m] and velocity [m/s]; q1: flow into the head
    side, q2: flow out of the rod side [m³/s]; A1, A2: areas [m²]; V01, V02: dead volumes [m³] (each
    chamber volume is floored at half its dead volume); leakage: internal leakage coefficient
    [m³/(s·Pa)]; beta: bulk modulus [Pa]. With ``limits``: relief flow k_relief·(p − p_crack) above the
    cracking pressure, and no further fall below p_min (cavitation floor) or rise above p_max (relief).
    """
    V1 = V01 + A1 * x
    V2 = V02 + A2 * (stroke - x)
    if V1 < 0.5 * V01:
        V1 = 0.5 * V01
    if V2 < 0.5 * V02:
        V2 = 0.5 * V02
    ql = leakage * (p1 - p2)
    qa = q1 - A1 * xd - ql
    qb = -q2 + A2 * xd + ql
    if limits:
        if p1 > p_crack:
            qa -= k_relief * (p1 - p_crack)
        if p2 > p_crack:
            qb -= k_relief * (p2 - p_crack)
        if (p1 <= p_min and qa < 0.0) or (p1 >= p_max and qa > 0.0):
            qa = 0.0
        if (p2 <= p_min and qb < 0.0) or (p2 >= p_max and qb > 0.0):
            qb = 0.0
    return beta / V1 * qa, beta / V2 * qb
