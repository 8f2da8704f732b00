"""Adaptive robust backstepping control (ARC, C1) of a valve-controlled single-rod cylinder, and its
deterministic-robust baseline (DRC, C2: the same law with adaptation off), after seed §4.1 and
Yao, Bu, Reedy & Chiu, "Adaptive robust motion control of single-rod hydraulic actuators: theory and
experiments", IEEE/ASME Trans. Mechatronics 5(1), 2000.

Model (seed eqs 4.1–4.5; signs re-derived from continuity, see below)::

    m·ẍ = F_h − b_v·ẋ − b_c·S_f(ẋ) + F_dn + F̃_d,        F_h = A1·P1 − A2·P2
    (V1/βe)·Ṗ1 = −A1·ẋ − C_i·(P1 − P2) + Q1,   V1 = V01 + A1·x
    (V2/βe)·Ṗ2 = +A2·ẋ + C_i·(P1 − P2) − Q2,   V2 = V02 − A2·x
    Q1 = k_v·g1·s,  Q2 = k_v·g2·s,   g1 = kq1·√ΔP1,  g2 = kq2·√ΔP2   (kq from the data sheet)
    s ≥ 0: ΔP1 = Ps − P1, ΔP2 = P2 − Pr;   s < 0: ΔP1 = P1 − Pr, ΔP2 = Ps − P2

    θ = [1/m, b_v/m, b_c/m, F_dn/m, βe, βe·C_i, βe·k_v]

with s the spool opening and k_v the valve's flow gain relative to its data sheet (1 nominal; a worn or
weaker valve has k_v < 1). θ7 = βe·k_v is the seventh parameter added here: without it a flow-gain error
of the valve is a non-parametric disturbance of step 2, with it the law adapts it. Then
ẍ = θ1·F_h − θ2·ẋ − θ3·S_f + θ4 + Δ and Ḟ_h = θ7·f_u·s − θ5·f_v − θ6·f_c with
f_u = A1·g1/V1 + A2·g2/V2 > 0, f_v = (A1²/V1 + A2²/V2)·ẋ, f_c = (A1/V1 + A2/V2)·(P1 − P2).

Step 1 (motion, seed 4.7–4.10)::

    z1 = x − x_r,  z2 = ẋ − ẋ_r + k1·z1,  ẋ_2eq = ẍ_r − k1·(ẋ − ẋ_r)
    F_hd  = F_hda + F_hds1 + F_hds2
    F_hda = (θ̂2·ẋ + θ̂3·S_f − θ̂4 + ẋ_2eq)/θ̂1,   F_hds1 = −k2·z2/θ1,min
    F_hds2 = −h2²·z2/(4·ε2·θ1,min),   h2 = √4·‖(θ_M,i·φ2,i)_i‖ + δ2 ≥ |φ2ᵀθ̃| + |Δ|
    ⇒ ż2 = θ1·z3 + θ1·(F_hds1 + F_hds2) − φ2ᵀθ̃ + Δ,   φ2 = [F_hda, −ẋ, −S_f, 1, 0, 0, 0],   z3 = F_h − F_hd

θ_M,i = θ_max,i − θ_min,i bounds |θ̃_i| on the projection set; δ2 [m/s²] bounds the lumped model error Δ
(``model_error_bound``). F_hds2 satisfies Yao's two conditions (checked by tests): z2·θ1·F_hds2 ≤ 0 and
z2·(θ1·F_hds2 − φ2ᵀθ̃ + Δ) ≤ ε2 for every θ in Ω_θ and |Δ| ≤ δ2 (since −y²/(4ε) + y ≤ ε).

Step 2 (force, seed 4.11–4.14)::

    Ḟ_hd = Ḟ_hdc + Ḟ_hdu
    Ḟ_hdc = ∂F_hd/∂t + ∂F_hd/∂x·ẋ + ∂F_hd/∂ẋ·ẍ̂ + ∂F_hd/∂θ̂·θ̂̇,   ẍ̂ = θ̂1·F_h − θ̂2·ẋ − θ̂3·S_f + θ̂4
    Ḟ_hdu = ∂F_hd/∂ẋ·(ẍ − ẍ̂) = ∂F_hd/∂ẋ·(−φ_aᵀθ̃ + Δ),   φ_a = [F_h, −ẋ, −S_f, 1, 0, 0, 0]
    u   = u_ca + u_cs1 + u_cs2
    u_ca  = [θ̂5·f_v + θ̂6·f_c + Ḟ_hdc − θ̂1·z2/w3]/(θ̂7·f_u)
    u_cs2 = −k3·z3/(θ7,min·f_u)                                   (the seed's linear term)
    u_cs1 = −w3·h3²·z3/(4·ε3·θ7,min·f_u),   h3 = √7·‖(θ_M,i·φ3,i)_i‖ + |∂F_hd/∂ẋ|·δ2 + δ3
    ⇒ ż3 = −θ1·z2/w3 + θ7·f_u·(u_cs1 + u_cs2) − φ3ᵀθ̃ − ∂F_hd/∂ẋ·Δ − (jerk term, see below)
    φ3 = [z2/w3 − F_hx2·F_h, F_hx2·ẋ, F_hx2·S_f, −F_hx2, −f_v, −f_c, f_u·ŝ_a],   F_hx2 = ∂F_hd/∂ẋ

(cross term: −θ1·z2/w3 is cancelled up to θ̃1 by u_ca; the rest is the first entry of φ3.) u_cs1 satisfies
w3·z3·θ7·f_u·u_cs1 ≤ 0 and w3·z3·(θ7·f_u·u_cs1 − φ3ᵀθ̃ − F_hx2·Δ − δ3-part) ≤ ε3 (tests).

**Normalised force error** (in place of a bare weight w3 = 1e-9): the force error enters the Lyapunov
function as the *velocity-equivalent* z̄3 = z3·θ1,n/κ [m/s], with θ1,n = 1/m of the data sheet
(``theta_initial[0]``) and κ = ``force_loop_rate`` [1/s] the rate at which the force loop is meant to close:
V = ½·z2² + ½·z̄3² + ½·θ̃ᵀΓ⁻¹θ̃, i.e. w3 = (θ1,n/κ)² [(m/s)²/N²], fixed by the data sheet and one rate, and
z2, z̄3 weigh alike in τ. The printed law (w3 = 1 with z3 in N) mixes m/s with N.

Adaptation (seed 4.6, 4.13): θ̂̇ = Proj(Γ·τ), τ = φ2·z2 + w3·φ3·z3, with Yao's discontinuous projection
Proj(•)_i = 0 where θ̂_i is on a bound of Ω_θ and •_i points out, •_i otherwise, implemented as
θ̂[k+1] = clip(θ̂[k] + dt·Γ·τ[k], θ_min, θ_max) (exact for a diagonal Γ). **Normalised rates**: the config
gives dimensionless γ_i and Γ_ii = γ_i·(θ_max,i − θ_min,i)²·Γ_0 with Γ_0 = 1 s/m² — every parameter then
moves through its whole projection range at the same rate per unit of normalised excitation, whatever its
units (1/kg next to Pa). Adaptation is frozen on ticks where the valve command saturates.

**Spool dynamics** (the rig's valve is a second-order lag, ω_v ≈ 120 rad/s, ζ ≈ 0.7 on its data sheet; the
seed's model takes s = u). Two treatments, both from the data-sheet ω_v, ζ (``spool``):
* the controller runs the spool model ŝ̈ = ω_v²·(u − ŝ) − 2ζω_v·ŝ̇ on its own commands and uses ŝ in the
  regressor of θ7 (φ3,7 = f_u·ŝ): the flow the valve actually delivers, so that the adaptation does not
  attribute the lag's flow error to βe·k_v and burst;
* phase lead: the commanded opening is u + T_l·u̇ with T_l = ``lead``·2ζ/ω_v (the first-order part of the
  lag's inverse, u̇ by a backward difference), which the robust gains otherwise have to absorb.

Documented choices
------------------
* **Calculable part** Ḟ_hdc is the directional derivative of F_hd(x, ẋ, x_r, ẋ_r, ẍ_r, θ̂) along
  (ẋ, ẍ̂, ẋ_r, ẍ_r, 0, θ̂̇) by central differences at h = ``DERIVATIVE_STEP`` = 1e-7 s and h/2, Richardson-combined (truncation
  O(h⁴), round-off ≈ 1e-8 of the value); F_hx2 = ∂F_hd/∂ẋ likewise. F_hds2's gain depends on the state, so closed forms would be long;
  tests check both against the plant by finite differences along the true dynamics. The reference jerk is
  *not* available (the planner publishes up to ẍ_p), so its term m̂·x⃛_r joins the incalculable part
  (bounded by δ3 in h3).
* **Sign errors in the seed's printed equations**: (4.5) prints +θ5·g2·u in Ṗ2 and (4.11) prints
  −θ5·x2·(−A1²/V1 − A2²/V2); continuity (4.3) with Q2 leaving chamber 2 gives −g2·u and −θ5·f_v, and
  φ3's entries 2–4 follow from −F_hx2·φ_a (the seed prints them with the opposite sign, inconsistent
  with its own first entry). This module uses the re-derived signs.
* The seed defines z3 = Ḟ_h − Ḟ_hd (a typo): z3 = F_h − F_hd is the error of the virtual control.
* The sign of u selects the g1/g2 branch: since θ̂7 > 0 and f_u > 0, sgn u = sgn of the numerator.
* ΔP under a square root is floored at ``min_pressure_drop`` so f_u never vanishes.
* Coulomb shape function S_f(v) = tanh(v / coulomb_velocity).
* Load-force estimate F̂_dn = θ̂4/θ̂1 [N] (seed Fig. 5.4): every constant force the model does not name.
* With Γ = 0 (or ``adapt: false``) the law is the DRC baseline C2 (θ̂ = θ̂(0), robust terms alike).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ehm.config import ConfigError, from_mapping
from ehm.control.base import (STATUS_OK, ControllerOutput, check_dt, neutral_output, read_measurement,
                              read_reference, require_names)

#: Names of the adapted parameters θ (seed §4.1, plus θ7 = βe·k_v).
PARAMETER_NAMES = ("inv_mass", "viscous_per_mass", "coulomb_per_mass", "load_per_mass",
                   "bulk_modulus", "bulk_modulus_times_leakage", "bulk_modulus_times_valve_gain")
N_THETA = len(PARAMETER_NAMES)

#: Time step [s] of the central differences of F_hd (calculable derivative, ∂F_hd/∂ẋ uses it × 1 m/s²).
DERIVATIVE_STEP = 1.0e-7

#: Γ_0 [s/m²]: unit of the normalised adaptation rates (Γ_ii = γ_i·(θ_max,i − θ_min,i)²·Γ_0).
RATE_UNIT = 1.0


@dataclass(frozen=True)
class SpoolModelParams:
    """The valve's spool dynamics as its data sheet gives them (controller side).

    natural_frequency : ω_v [rad/s] (> 0). damping : ζ [-] (> 0).
    enabled : run the spool model ŝ (regressor of θ7). lead : fraction of the lead T_l = lead·2ζ/ω_v
    added to the command (0 = none, 1 = the lag's first-order inverse), in [0, 1].
    """

    natural_frequency: float = 120.0
    damping: float = 0.7
    enabled: bool = True
    lead: float = 0.0

    def validate(self):
        if not (self.natural_frequency > 0.0 and self.damping > 0.0):
            raise ValueError("spool natural_frequency and damping must be > 0")
        if not 0.0 <= self.lead <= 1.0:
            raise ValueError(f"spool lead must be in [0, 1], got {self.lead}")


@dataclass(frozen=True)
class ArcCylinderModel:
    """Nominal (data-sheet) model and adaptation set-up of one cylinder for ARC/DRC.

    Parameters
    ----------
    head_area, rod_area : float
        Piston areas A1 (head/cap side) and A2 (rod side) [m²].
    head_volume_at_zero, rod_volume_at_zero : float
        Chamber volumes V01, V02 at x = 0 (rod fully retracted), incl. lines [m³];
        V1 = V01 + A1·x, V2 = V02 − A2·x.
    flow_gain_head, flow_gain_rod : float
        kq1, kq2 of the data sheet: flow per unit normalised command per √Pa [m³/(s·√Pa)].
    supply_pressure, tank_pressure : float
        Nominal Ps, Pr [Pa] (used unless ``use_measured_supply`` and the measurement has them).
    theta_initial, theta_min, theta_max : tuple of 7 float
        θ̂(0) and the projection bounds Ω_θ for θ = [1/m [1/kg], b_v/m [1/s], b_c/m [m/s²],
        F_dn/m [m/s²], βe [Pa], βe·C_i [m³/s], βe·k_v [Pa]] (C_i in m³/(s·Pa), k_v relative).
    adaptation_rate : tuple of 7 float
        Normalised rates γ_i ≥ 0 [-]: Γ_ii = γ_i·(θ_max,i − θ_min,i)² [s/m²·θ_i²].
    """

    head_area: float
    rod_area: float
    head_volume_at_zero: float
    rod_volume_at_zero: float
    flow_gain_head: float
    flow_gain_rod: float
    supply_pressure: float
    tank_pressure: float
    theta_initial: tuple[float, ...]
    theta_min: tuple[float, ...]
    theta_max: tuple[float, ...]
    adaptation_rate: tuple[float, ...]

    def validate(self):
        """Raise ValueError for non-physical values or inconsistent θ bounds."""
        for name in ("head_area", "rod_area", "head_volume_at_zero", "rod_volume_at_zero",
                     "flow_gain_head", "flow_gain_rod"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.supply_pressure > self.tank_pressure >= 0.0:
            raise ValueError("need supply_pressure > tank_pressure >= 0")
        for name in ("theta_initial", "theta_min", "theta_max", "adaptation_rate"):
            if len(getattr(self, name)) != N_THETA:
                raise ValueError(f"{name} must have {N_THETA} entries {PARAMETER_NAMES}, "
                                 f"got {len(getattr(self, name))}")
        for i, pname in enumerate(PARAMETER_NAMES):
            lo, hi, t0 = self.theta_min[i], self.theta_max[i], self.theta_initial[i]
            if not lo <= t0 <= hi:
                raise ValueError(f"theta_initial[{i}] ({pname}) = {t0} outside [{lo}, {hi}]")
            if self.adaptation_rate[i] < 0.0:
                raise ValueError(f"adaptation_rate[{i}] ({pname}) must be >= 0")
        for i in (0, 4, 6):
            if not self.theta_min[i] > 0.0:
                raise ValueError(f"theta_min[{i}] ({PARAMETER_NAMES[i]}) must be > 0")

    @property
    def gamma(self) -> tuple[float, ...]:
        """Γ_ii from the normalised rates [θ_i²·s/m²]."""
        return tuple(g * (hi - lo) ** 2 * RATE_UNIT
                     for g, lo, hi in zip(self.adaptation_rate, self.theta_min, self.theta_max))

    @property
    def force_scale(self) -> float:
        """θ1,n = 1/m of the data sheet [1/kg] (normalises z3, see the module docstring)."""
        return self.theta_initial[0]


@dataclass(frozen=True)
class ArcParams:
    """ARC/DRC gains and per-cylinder nominal models (section of ``config/control/arc.yaml``).

    Parameters
    ----------
    k1 : float
        Position-error filter gain [1/s] (z2 = ż1 + k1·z1).
    k2 : float
        Step-1 linear robust gain [1/s] (F_hds1 = −k2·z2/θ1,min).
    k3 : float
        Step-2 linear robust gain [1/s] (u_cs2 = −k3·z3/(θ7,min·f_u)).
    coulomb_velocity : float
        Velocity scale v_s of S_f(v) = tanh(v/v_s) [m/s].
    min_pressure_drop : float
        Floor on ΔP under the valve square roots [Pa].
    command_limit : float
        |u| limit of the normalised spool command (1 for the plant).
    use_measured_supply : bool
        Use the measurement's supply/tank pressures when they are finite and Ps > Pr.
    force_loop_rate : float
        κ [1/s] of the z3 normalisation z̄3 = z3·θ1,n/κ (w3 = (θ1,n/κ)²).
    robust_bound_step1, robust_bound_step2 : float
        ε2, ε3 [m²/s³]: the bounds Yao's conditions put on z2·ż2 and z̄3·ż̄3 from the uncertainties; smaller
        means stronger nonlinear robust feedback (F_hds2, u_cs1).
    model_error_bound : float
        δ2 [m/s²]: assumed bound of the lumped acceleration model error Δ.
    force_rate_error_bound : float
        δ3 [N/s]: assumed bound of what the force step leaves incalculable (reference jerk term).
    spool : SpoolModelParams
        The valve's data-sheet spool dynamics (model in the regressor, optional lead).
    adapt : bool
        True for ARC (C1); False for DRC (C2, θ̂ fixed at theta_initial).
    cylinders : dict name -> ArcCylinderModel
    """

    k1: float
    k2: float
    k3: float
    coulomb_velocity: float
    min_pressure_drop: float
    command_limit: float
    use_measured_supply: bool
    force_loop_rate: float
    robust_bound_step1: float
    robust_bound_step2: float
    model_error_bound: float
    force_rate_error_bound: float
    cylinders: dict[str, ArcCylinderModel]
    spool: SpoolModelParams = field(default_factory=SpoolModelParams)
    adapt: bool = True

    def validate(self):
        """Raise ValueError for non-positive gains/limits."""
        for name in ("k1", "k2", "k3", "coulomb_velocity", "min_pressure_drop", "command_limit",
                     "force_loop_rate", "robust_bound_step1", "robust_bound_step2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("model_error_bound", "force_rate_error_bound"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.cylinders:
            raise ValueError("cylinders must name at least one cylinder")


@dataclass
class ArcTerms:
    """Intermediate quantities of one ARC evaluation (for tests and diagnostics), SI units.

    w3 [(m/s)²/N²]; F_hds1, F_hds2 [N]; u_ca, u_cs1, u_cs2 [-] (u_raw = their sum); h2 [m/s²], h3 [N/s].
    """

    z1: float
    z2: float
    z3: float
    F_h: float
    F_hd: float
    F_hda: float
    F_hds1: float
    F_hds2: float
    dF_dx2: float
    F_hd_dot_c: float
    f_u: float
    f_v: float
    f_c: float
    w3: float
    h2: float
    h3: float
    u_ca: float
    u_cs1: float
    u_cs2: float
    u_raw: float
    phi2: list = field(default_factory=list)
    phi3: list = field(default_factory=list)


def _step1(p: ArcParams, m: ArcCylinderModel, th, x, v, xr, vr, ar):
    """F_hd and its parts at one point: (F_hd, F_hda, F_hds1, F_hds2, z2, h2, Sf)."""
    th1, th2, th3, th4 = th[0], th[1], th[2], th[3]
    z1 = x - xr
    ev = v - vr
    z2 = ev + p.k1 * z1
    x2eq_dot = ar - p.k1 * ev
    Sf = math.tanh(v / p.coulomb_velocity)
    F_hda = (th2 * v + th3 * Sf - th4 + x2eq_dot) / th1
    tM = [hi - lo for lo, hi in zip(m.theta_min, m.theta_max)]
    s2 = (tM[0] * F_hda) ** 2 + (tM[1] * v) ** 2 + (tM[2] * Sf) ** 2 + tM[3] ** 2
    h2 = 2.0 * math.sqrt(s2) + p.model_error_bound          # √4·‖·‖ ≥ Σ|·| over the 4 entries
    F_hds1 = -p.k2 * z2 / m.theta_min[0]
    F_hds2 = -h2 * h2 * z2 / (4.0 * p.robust_bound_step1 * m.theta_min[0])
    return F_hda + F_hds1 + F_hds2, F_hda, F_hds1, F_hds2, z2, h2, Sf


def arc_terms(p: ArcParams, m: ArcCylinderModel, theta, theta_dot, x, v, P1, P2, xr, vr, ar, Ps, Pr,
              jerk: float = 0.0, spool_estimate: float | None = None) -> ArcTerms:
    """Evaluate the ARC law for one cylinder (pure function, no state change).

    Parameters
    ----------
    p, m : ArcParams, ArcCylinderModel
    theta, theta_dot : sequence of 7 float
        θ̂ and its rate of the previous tick (θ̂̇, used in Ḟ_hdc).
    x, v, P1, P2 : float
        Measured position [m], velocity [m/s], head/rod pressures [Pa].
    xr, vr, ar : float
        Reference position, velocity, acceleration [m, m/s, m/s²].
    Ps, Pr : float
        Supply and tank pressure [Pa].
    jerk : float
        Reference jerk [m/s³]; 0 in the controller (not available), exposed for tests.
    spool_estimate : float, optional
        ŝ for the regressor φ3,7 = f_u·ŝ [-]; None: the adaptive part u_ca itself (s = u).

    Returns
    -------
    ArcTerms (u_raw is the unsaturated valve command).

    Raises
    ------
    ValueError
        If a chamber volume is not positive at ``x``.
    """
    th = list(theta)
    th1, th5, th6, th7 = th[0], th[4], th[5], th[6]
    A1, A2 = m.head_area, m.rod_area
    V1 = m.head_volume_at_zero + A1 * x
    V2 = m.rod_volume_at_zero - A2 * x
    if not (V1 > 0.0 and V2 > 0.0):
        raise ValueError(f"chamber volume not positive at x = {x} m (V1 = {V1}, V2 = {V2})")
    F_h = A1 * P1 - A2 * P2
    F_hd, F_hda, F_hds1, F_hds2, z2, h2, Sf = _step1(p, m, th, x, v, xr, vr, ar)
    z1 = x - xr
    z3 = F_h - F_hd
    acc_hat = th1 * F_h - th[1] * v - th[2] * Sf + th[3]
    # calculable derivative: central difference along (ẋ, ẍ̂, ẋ_r, ẍ_r + h·jerk, θ̂̇)
    h = DERIVATIVE_STEP
    td = list(theta_dot)

    def along(sg):
        return _step1(p, m, [a + sg * b for a, b in zip(th, td)], x + sg * v, v + sg * acc_hat,
                      xr + sg * vr, vr + sg * ar, ar + sg * jerk)[0]

    # central differences at h and h/2, Richardson-combined (truncation O(h⁴))
    d_h = (along(h) - along(-h)) / (2.0 * h)
    d_h2 = (along(0.5 * h) - along(-0.5 * h)) / h
    F_hd_dot_c = (4.0 * d_h2 - d_h) / 3.0
    def in_v(dv):
        return _step1(p, m, th, x, v + dv, xr, vr, ar)[0]

    dF_dx2 = (4.0 * (in_v(0.5 * h) - in_v(-0.5 * h)) / h - (in_v(h) - in_v(-h)) / (2.0 * h)) / 3.0
    a1v, a2v = A1 / V1, A2 / V2
    f_v = (A1 * a1v + A2 * a2v) * v
    f_c = (a1v + a2v) * (P1 - P2)
    kappa_n = m.force_scale / p.force_loop_rate
    w3 = kappa_n * kappa_n
    num_a = th5 * f_v + th6 * f_c + F_hd_dot_c - th1 * z2 / w3
    # regressor of step 2 without the θ7 entry (needed for h3 before u is known)
    phi3 = [z2 / w3 - dF_dx2 * F_h, dF_dx2 * v, dF_dx2 * Sf, -dF_dx2, -f_v, -f_c, 0.0]
    tM = [hi - lo for lo, hi in zip(m.theta_min, m.theta_max)]
    # valve branch: sgn u = sgn of the total numerator (θ̂7, f_u > 0); h3 uses the u_ca of that branch
    dpmin = p.min_pressure_drop

    def fu_of(sign):
        if sign >= 0.0:
            dp1, dp2 = Ps - P1, P2 - Pr
        else:
            dp1, dp2 = P1 - Pr, Ps - P2
        g1 = m.flow_gain_head * math.sqrt(dp1 if dp1 > dpmin else dpmin)
        g2 = m.flow_gain_rod * math.sqrt(dp2 if dp2 > dpmin else dpmin)
        return a1v * g1 + a2v * g2

    def total(f_u):
        u_ca = num_a / (th7 * f_u)
        phi3[6] = f_u * (u_ca if spool_estimate is None else spool_estimate)
        s3 = sum((tM[j] * phi3[j]) ** 2 for j in range(N_THETA))
        h3 = math.sqrt(N_THETA * s3) + abs(dF_dx2) * p.model_error_bound + p.force_rate_error_bound
        u_cs2 = -p.k3 * z3 / (m.theta_min[6] * f_u)
        u_cs1 = -w3 * h3 * h3 * z3 / (4.0 * p.robust_bound_step2 * m.theta_min[6] * f_u)
        return u_ca, u_cs1, u_cs2, h3

    f_u = fu_of(1.0)
    u_ca, u_cs1, u_cs2, h3 = total(f_u)
    if u_ca + u_cs1 + u_cs2 < 0.0:
        f_u = fu_of(-1.0)
        u_ca, u_cs1, u_cs2, h3 = total(f_u)
    u_raw = u_ca + u_cs1 + u_cs2
    return ArcTerms(z1=z1, z2=z2, z3=z3, F_h=F_h, F_hd=F_hd, F_hda=F_hda, F_hds1=F_hds1, F_hds2=F_hds2,
                    dF_dx2=dF_dx2, F_hd_dot_c=F_hd_dot_c, f_u=f_u, f_v=f_v, f_c=f_c, w3=w3, h2=h2, h3=h3,
                    u_ca=u_ca, u_cs1=u_cs1, u_cs2=u_cs2, u_raw=u_raw,
                    phi2=[F_hda, -v, -Sf, 1.0, 0.0, 0.0, 0.0], phi3=list(phi3))


class AdaptiveRobustController:
    """ARC (C1) / DRC (C2) for one or more valve-controlled cylinders (mode ``"spool"``).

    Parameters
    ----------
    params : ArcParams
        Gains and per-cylinder nominal models; every name must appear in ``params.cylinders``.
    names : sequence of str
        Cylinder names, in the order of the signal arrays.

    Attributes
    ----------
    names, kind (``"arc"`` or ``"drc"``), mode (``"spool"``), parameter_names, theta (n×7 copy).

    Raises
    ------
    ConfigError
        If a name has no entry in ``params.cylinders`` (key ``cylinders.<name>``).
    """

    mode = "spool"
    parameter_names = PARAMETER_NAMES
    #: the law reads the chamber pressures of the measurement (the node then waits for /ehm/hydraulics)
    reads_pressures = True

    def __init__(self, params: ArcParams, names):
        self.names = require_names(names)
        self.params = params
        self.kind = "arc" if params.adapt else "drc"
        missing = [n for n in self.names if n not in params.cylinders]
        if missing:
            raise ConfigError(f"cylinders.{missing[0]}", "no nominal model for this cylinder")
        self._models = [params.cylinders[n] for n in self.names]
        self._gamma = [m.gamma for m in self._models]
        self.reset(None)

    @classmethod
    def from_mapping(cls, mapping, names, adapt: bool | None = None):
        """Build from a config mapping (``adapt`` overrides the mapping's value if given)."""
        params = from_mapping(ArcParams, mapping)
        if adapt is not None and adapt != params.adapt:
            params = dataclasses.replace(params, adapt=adapt)
        return cls(params, names)

    @property
    def theta(self) -> np.ndarray:
        """Current θ̂, shape (n, 7)."""
        return np.array(self._theta, dtype=float)

    @property
    def spool_estimate(self) -> np.ndarray:
        """ŝ of the controller's spool model per cylinder [-]."""
        return np.array([s[0] for s in self._spool], dtype=float)

    def load_force_estimate(self) -> np.ndarray:
        """F̂_dn = θ̂4/θ̂1 per cylinder [N]."""
        return np.array([t[3] / t[0] for t in self._theta])

    def reset(self, meas=None) -> None:
        """Restore θ̂ = θ̂(0), zero θ̂̇, the spool model at rest (``meas`` unused)."""
        self._theta = [list(m.theta_initial) for m in self._models]
        self._theta_dot = [[0.0] * N_THETA for _ in self._models]
        self._spool = [[0.0, 0.0] for _ in self._models]     # ŝ, ŝ̇
        self._u_prev = [None for _ in self._models]

    def _advance_spool(self, i: int, u: float, dt: float) -> None:
        """ŝ one tick on with the command u held (semi-implicit Euler, 4 substeps)."""
        sp = self.params.spool
        w, z = sp.natural_frequency, sp.damping
        s, sd = self._spool[i]
        h = dt / 4.0
        for _ in range(4):
            sd += h * (w * w * (u - s) - 2.0 * z * w * sd)
            s += h * sd
        self._spool[i] = [s, sd]

    def update(self, ref, meas, dt) -> ControllerOutput:
        """One control tick: valve commands in [−limit, limit], θ̂ update, load-force estimate.

        Parameters
        ----------
        ref : Reference
            x_r, ẋ_r, ẍ_r per cylinder [m, m/s, m/s²].
        meas : CylinderMeasurement
            x, ẋ, P1, P2 per cylinder (and supply/tank pressure) [m, m/s, Pa].
        dt : float
            Control period [s].

        Returns
        -------
        ControllerOutput
            Never raises for bad inputs: NaN/inf/missing/wrong-length data or dt ≤ 0 give command 0,
            ``ok=False`` and a ``status`` text; θ̂ and the spool model are then left unchanged.
        """
        n = len(self.names)
        p = self.params
        try:
            dt = check_dt(dt)
            xr, vr, ar = read_reference(ref, n)
            x, v, P1, P2 = read_measurement(meas, n, pressures=self.reads_pressures)
        except ValueError as exc:
            return neutral_output(n, self.mode, str(exc), self.parameter_names, self._theta)
        Ps_meas = getattr(meas, "supply_pressure", math.nan)
        Pr_meas = getattr(meas, "tank_pressure", math.nan)
        measured_ok = (p.use_measured_supply and isinstance(Ps_meas, (int, float))
                       and isinstance(Pr_meas, (int, float)) and math.isfinite(Ps_meas)
                       and math.isfinite(Pr_meas) and Ps_meas > Pr_meas)
        lim = p.command_limit
        use_spool = p.spool.enabled
        lead = p.spool.lead * 2.0 * p.spool.damping / p.spool.natural_frequency
        cmd, sat, e, ev = [0.0] * n, [False] * n, [0.0] * n, [0.0] * n
        results = []
        for i, m in enumerate(self._models):
            Ps, Pr = (Ps_meas, Pr_meas) if measured_ok else (m.supply_pressure, m.tank_pressure)
            try:
                t = arc_terms(p, m, self._theta[i], self._theta_dot[i], x[i], v[i], P1[i], P2[i],
                              xr[i], vr[i], ar[i], Ps, Pr,
                              spool_estimate=self._spool[i][0] if use_spool else None)
            except (ValueError, ZeroDivisionError, OverflowError) as exc:
                return neutral_output(n, self.mode, f"{self.names[i]}: {exc}", self.parameter_names,
                                      self._theta)
            u = t.u_raw
            if lead > 0.0 and self._u_prev[i] is not None:
                u = u + lead * (t.u_raw - self._u_prev[i]) / dt
            if not math.isfinite(u):
                return neutral_output(n, self.mode, f"{self.names[i]}: non-finite valve command",
                                      self.parameter_names, self._theta)
            s = not (-lim <= u <= lim)
            if s:
                u = lim if u > 0 else -lim
            cmd[i], sat[i], e[i], ev[i] = u, s, t.z1, v[i] - vr[i]
            results.append(t)
        new_theta, new_dot = [], []
        for i, m in enumerate(self._models):
            t, th = results[i], self._theta[i]
            self._u_prev[i] = t.u_raw
            if use_spool:
                self._advance_spool(i, cmd[i], dt)
            if p.adapt and not sat[i]:
                z2, wz3 = t.z2, t.w3 * t.z3
                g = self._gamma[i]
                th_new, dot = [], []
                for j in range(N_THETA):
                    val = th[j] + dt * g[j] * (t.phi2[j] * z2 + t.phi3[j] * wz3)
                    lo, hi = m.theta_min[j], m.theta_max[j]
                    val = lo if val < lo else (hi if val > hi else val)
                    th_new.append(val)
                    dot.append((val - th[j]) / dt)
                new_theta.append(th_new)
                new_dot.append(dot)
            else:
                new_theta.append(th)
                new_dot.append([0.0] * N_THETA)
        self._theta, self._theta_dot = new_theta, new_dot
        return ControllerOutput(command=np.array(cmd), mode=self.mode, saturated=np.array(sat),
                                position_error=np.array(e), velocity_error=np.array(ev),
                                parameter_names=self.parameter_names,
                                parameter_estimates=np.array(new_theta),
                                load_force_estimate=np.array([t_[3] / t_[0] for t_ in new_theta]),
                                ok=True, status=STATUS_OK)
