"""The plant's true values of what a controller estimates, for the figures (no ROS import).

The single-cylinder rig's plant (``ehm.plant.cylinder``) is the seed's model (4.1)–(4.3); the uncertain
parameter vector the ARC controller adapts (seed §4.1, ``ehm.control.arc.PARAMETER_NAMES``) is

    θ = [θ1, θ2, θ3, θ4, θ5, θ6, θ7] = [1/m, b_v/m, b_c/m, F_dn/m, βe, βe·C_i, βe·k_v]

with m the moving mass [kg], b_v the viscous friction [N·s/m], b_c the Coulomb friction amplitude [N],
F_dn the nominal lumped load [N] — here the plant's constant load plus its external force profile at
time t, so θ4 is time-varying when a force step acts —, βe the bulk modulus [Pa] and C_i the internal
leakage coefficient [m³/(s·Pa)] and k_v the valve's flow gain relative to the controller's data sheet
(plant kq1 / nominal kq1; only known given that nominal, else θ7 is left out). :func:`true_theta` evaluates it from a plant parameter mapping (a
machine file's ``plant`` section with the scenario's overrides, as a bag's run record stores it:
``ehm.runrecord.plant_parameters``).

One caveat for θ3: the plant's Coulomb term is F_c·tanh(ẋ/v_c) with its own v_c, the controller's shape
function S_f its own; θ3 = F_c/m is the amplitude both share, not a property of the controller's model.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence

import numpy as np

#: Symbols and units of θ (seed §4.1), in the order of ehm.control.arc.PARAMETER_NAMES.
THETA_SYMBOLS = (r"$1/m$", r"$b_v/m$", r"$b_c/m$", r"$F_{dn}/m$", r"$\beta_e$", r"$\beta_e C_i$",
                 r"$\beta_e k_v$")
THETA_UNITS = ("1/kg", "1/s", "m/s²", "m/s²", "Pa", "m³/s", "Pa")


def force_profile_values(components: Sequence[Mapping[str, Any]] | None, t) -> np.ndarray:
    """External force F_ext(t) [N] of a scenario's ``plant.force_profile`` components at times ``t`` [s]."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if not components:
        return np.zeros(t.shape)
    from ehm.plant.force_profile import ForceProfile

    profile = ForceProfile.from_mapping(list(components))
    return np.array([profile(float(tk)) for tk in t])


def true_load(plant: Mapping[str, Any], t, force_profile: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
    """F_dn(t) = constant load + F_ext(t) [N] (positive pushes the rod out) at times ``t`` [s]."""
    return float(plant.get("constant_load", 0.0)) + force_profile_values(force_profile, t)


def true_theta(plant: Mapping[str, Any], t, force_profile: Sequence[Mapping[str, Any]] | None = None,
               nominal_flow_gain: Optional[float] = None) -> np.ndarray:
    """θ(t) = [1/m, b_v/m, b_c/m, F_dn(t)/m, βe, βe·C_i(, βe·k_v)] of a cylinder-rig plant mapping, shape
    (len(t), 6), or (len(t), 7) when ``nominal_flow_gain`` (the controller's data-sheet kq1 [m³/(s·√Pa)]) is
    given: k_v = plant ``valve.kq1`` / nominal_flow_gain.

    ``plant`` needs ``mass`` [kg] (> 0), ``viscous_friction`` [N·s/m], ``coulomb_friction`` [N],
    ``bulk_modulus`` [Pa], ``leakage`` [m³/(s·Pa)] and optionally ``constant_load`` [N]; ``force_profile``
    is the scenario's list of force components. Raises KeyError/ValueError for a mapping that is not a
    rig's.
    """
    m = float(plant["mass"])
    if not m > 0:
        raise ValueError(f"plant mass must be > 0 kg, got {m}")
    f_dn = true_load(plant, t, force_profile)
    th = np.empty((f_dn.size, 6 if nominal_flow_gain is None else 7))
    th[:, 0] = 1.0 / m
    th[:, 1] = float(plant["viscous_friction"]) / m
    th[:, 2] = float(plant["coulomb_friction"]) / m
    th[:, 3] = f_dn / m
    th[:, 4] = float(plant["bulk_modulus"])
    th[:, 5] = float(plant["bulk_modulus"]) * float(plant["leakage"])
    if nominal_flow_gain is not None:
        if not float(nominal_flow_gain) > 0:
            raise ValueError(f"nominal_flow_gain must be > 0, got {nominal_flow_gain}")
        th[:, 6] = float(plant["bulk_modulus"]) * float(plant["valve"]["kq1"]) / float(nominal_flow_gain)
    return th


def nominal_flow_gain_of(controller: Optional[Mapping[str, Any]]) -> Optional[float]:
    """The data-sheet kq1 [m³/(s·√Pa)] of an ARC parameter mapping (``cylinders.cylinder.flow_gain_head``)."""
    try:
        return float(controller["cylinders"]["cylinder"]["flow_gain_head"])
    except (KeyError, TypeError, ValueError):
        return None


def true_theta_of_record(record: Optional[Mapping[str, Any]], t) -> Optional[np.ndarray]:
    """θ(t) of a bag's run record (``ehm.runrecord``) if it is a cylinder-rig run, else None."""
    if not record or not record.get("scenario"):
        return None
    plant_cfg = record["scenario"].get("plant") or {}
    if plant_cfg.get("kind", "cylinder") != "cylinder":
        return None
    from ehm.runrecord import plant_parameters

    try:
        kq = nominal_flow_gain_of((record.get("resolved") or {}).get("controller"))
        return true_theta(plant_parameters(record), t, plant_cfg.get("force_profile"), kq)
    except (KeyError, TypeError, ValueError):
        return None


def true_load_of_record(record: Optional[Mapping[str, Any]], t) -> Optional[np.ndarray]:
    """F_dn(t) [N] of a bag's run record if it is a cylinder-rig run, else None."""
    th = true_theta_of_record(record, t)
    return None if th is None else th[:, 3] / th[:, 0]
