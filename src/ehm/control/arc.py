"""Adaptive robust backstepping control (ARC, C1) of a valve-controlled single-rod cylinder, and its
deterministic-robust baseline (DRC, C2: the same law with adaptation off).

Model (seed eqs 4.1–4.5; signs re-derived from continuity, see below)::

    m·ẍ = F_h − b_v·ẋ − b_c·S_f(ẋ) + F_dn + F̃_d,        F_h = A1·P1 − A2·P2
    (V1/βe)·Ṗ1 = −A1·ẋ − C_i·(P1 − P2) + Q1,   V1 = V01 + A1·x
    (V2/βe)·Ṗ2 = +A2·ẋ + C_i·(P1 − P2) − Q2,   V2 = V02 − A2·x
    Q1 = g1·u,  Q2 = g2·u,   g1 = kq1·√ΔP1,  g2 = kq2·√ΔP2
    u ≥ 0: ΔP1 = Ps − P1, ΔP2 = P2 − Pr;   u < 0: ΔP1 = P1 − Pr, ΔP2 = Ps − P2

    θ = [1/m, b_v/m, b_c/m, F_dn/m, βe, βe·C_i]

so that ẍ = θ1·F_h − θ2·ẋ − θ3·S_f + θ4 + Δ and
Ḟ_h = θ5·(f_u·u − f_v) − θ6·f_c with f_u = A1·g1/V1 + A2·g2/V2 > 0,
f_v = (A1²/V1 + A2²/V2)·ẋ, f_c = (A1/V1 + A2/V2)·(P1 − P2).

Step 1 (motion, seed 4.7–4.10)::

    z1 = x − x_r,  z2 = ẋ − ẋ_r + k1·z1,  ẋ_2eq = ẍ_r − k1·(ẋ − ẋ_r)
    F_hda = (θ̂2·ẋ + θ̂3·S_f − θ̂4 + ẋ_2eq)/θ̂1,   F_hds = −k2·z2/θ1,min
    ⇒ ż2 = θ1·z3 + θ1·F_hds − φ2ᵀθ̃ + Δ,   φ2 = [F_hda, −ẋ, −S_f, 1, 0, 0],   z3 = F_h − F_hd

Step 2 (force, seed 4.11–4.14)::

    Ḟ_hd = Ḟ_hdc + Ḟ_hdu
    Ḟ_hdc = ∂F_hd/∂t + ∂F_hd/∂x·ẋ + ∂F_hd/∂ẋ·ẍ̂ + ∂F_hd/∂θ̂·θ̂̇,   ẍ̂ = θ̂1·F_h − θ̂2·ẋ − θ̂3·S_f + θ̂4
    Ḟ_hdu = ∂F_hd/∂ẋ·(ẍ − ẍ̂) = ∂F_hd/∂ẋ·(−φ_aᵀθ̃ + Δ),   φ_a = [F_h, −ẋ, −S_f, 1, 0, 0]
    u = [θ̂5·f_v + θ̂6·f_c + Ḟ_hdc − θ̂1·z2/w3]/(θ̂5·f_u) − k3·z3/(θ5,min·f_u)
    ⇒ ż3 = −θ1·z2/w3 + θ̂5·f_u·u_s − φ3ᵀθ̃ − ∂F_hd/∂ẋ·Δ     (jerk term aside, see below)
    φ3 = [z2/w3 − F_hx2·F_h, F_hx2·ẋ, F_hx2·S_f, −F_hx2, f_u·u − f_v, −f_c],   F_hx2 = ∂F_hd/∂ẋ

Adaptation (seed 4.6, 4.13): θ̂̇ = Proj(Γ·τ), τ = φ2·z2 + w3·φ3·z3 from V = ½z2² + ½w3·z3² + ½θ̃ᵀΓ⁻¹θ̃
(the seed prints w3 = 1; here w3 = ``force_error_weight`` balances the units),
implemented as θ̂[k+1] = clip(θ̂[k] + dt·Γ·τ[k], θ_min, θ_max) — the discontinuous projection for a
diagonal Γ. Adaptation is frozen on ticks where the valve command saturates.

Documented choices
------------------
* **Calculable part** Ḟ_hdc uses the reference (x_r, ẋ_r, ẍ_r), the measured x, ẋ, P1, P2, the model
  acceleration ẍ̂ and θ̂̇ of the previous tick. The reference jerk is *not* available (the planner
  publishes up to ẍ_p, held constant between samples), so its term m̂·x⃛_r is left out: it joins the
  **incalculable part** together with Ḟ_hdu (true-acceleration error), both dominated by the robust
  gain k3.
* **Robust terms**: F_hds2 and u_cs2 are chosen as the linear "large-gain" forms (arc.md §2.2): the
  nonlinear-damping gains h²/(4ε) for constant bounds are folded into k2 and k3, so
  F_hds = −k2·z2/θ1,min and u_s = −k3·z3/(θ5,min·f_u). Division by the lower bounds guarantees the
  closed-loop gains are at least k2 and k3 whatever θ̂ is.
* **Sign errors in the seed's printed equations**: (4.5) prints +θ5·g2·u in Ṗ2 and (4.11) prints
  −θ5·x2·(−A1²/V1 − A2²/V2); continuity (4.3) with Q2 leaving chamber 2 gives −g2·u and −θ5·f_v, and
  φ3's entries 2–4 follow from −F_hx2·φ_a (the seed prints them with the opposite sign, inconsistent
  with its own first entry). This module uses the re-derived signs; tests check the error identities
  above by finite differences.
* The seed defines z3 = Ḟ_h − Ḟ_hd (a typo): z3 = F_h − F_hd is the error of the virtual control.
* The sign of u selects the g1/g2 branch: since θ̂5 > 0 and f_u > 0, sgn u = sgn of the numerator.
* ΔP under a square root is floored at ``min_pressure_drop`` so f_u never vanishes.
* Coulomb shape function S_f(v) = tanh(v / coulomb_velocity).
* Load-force estimate F̂_dn = θ̂4/θ̂1 [N] (seed Fig. 5.4). It contains every constant force the model
  does not name (gravity, a constant external load, a friction bias) and, since θ̂4 also absorbs what
  the model misses during motion (spool lag, regularised √ of the plant), a motion-correlated bias
  (≈ ±400 N on the rig during the Case 2 sine); a *change* of load shows up accurately in it.
* The spool dynamics (120 rad/s on the rig) are not in the model; they bound the usable k3 and Γ.
  ``config/control/arc.yaml`` adapts θ4 only (other Γ entries 0), see the notes there.
* With Γ = 0 (or ``adapt: false``) the law is the DRC baseline C2.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ehm.config import ConfigError, from_mapping
from ehm.control.base import (STATUS_OK, ControllerOutput, check_dt, neutral_output, read_measurement,
                              read_reference, require_names)

#: Names of the adapted parameters θ (seed §4.1).
PARAMETER_NAMES = ("inv_mass", "viscous_per_mass", "coulomb_per_mass", "load_per_mass",
                   "bulk_modulus", "bulk_modulus_times_leakage")
N_THETA = len(PARAMETER_NAMES)


@dataclass(frozen=True)
class ArcCylinderModel:
    """Nominal model and adaptation set-up of one cylinder for ARC/DRC.

    Parameters
    ----------
    head_area, rod_area : float
        Piston areas A1 (head/cap side) and A2 (rod side) [m²].
    head_volume_at_zero, rod_volume_at_zero : float
        Chamber volumes V01, V02 at x = 0 (rod fully retracted), incl. lines [m³];
        V1 = V01 + A1·x, V2 = V02 − A2·x.
    flow_gain_head, flow_gain_rod : float
        kq1, kq2: flow per unit normalised command per √Pa [m³/(s·√Pa)].
    supply_pressure, tank_pressure : float
        Nominal Ps, Pr [Pa] (used unless ``use_measured_supply`` and the measurement has them).
    theta_initial, theta_min, theta_max : tuple of 6 float
        θ̂(0) and the projection bounds for θ = [1/m [1/kg], b_v/m [1/s], b_c/m [m/s²],
        F_dn/m [m/s²], βe [Pa], βe·C_i [m³/s]] (C_i in m³/(s·Pa)).
    adaptation_rate : tuple of 6 float
        Diagonal of Γ (≥ 0), in units of θ_i² per unit of τ_i per second.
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
        if not self.theta_min[0] > 0.0:
            raise ValueError("theta_min[0] (1/m) must be > 0")
        if not self.theta_min[4] > 0.0:
            raise ValueError("theta_min[4] (bulk modulus) must be > 0")


@dataclass(frozen=True)
class ArcParams:
    """ARC/DRC gains and per-cylinder nominal models (section of ``config/control/arc.yaml``).

    Parameters
    ----------
    k1 : float
        Position-error filter gain [1/s] (z2 = ż1 + k1·z1).
    k2 : float
        Step-1 robust feedback gain [1/s] (F_hds = −k2·z2/θ1,min).
    k3 : float
        Step-2 robust feedback gain [1/s] (u_s = −k3·z3/(θ5,min·f_u)).
    coulomb_velocity : float
        Velocity scale v_s of S_f(v) = tanh(v/v_s) [m/s].
    min_pressure_drop : float
        Floor on ΔP under the valve square roots [Pa].
    command_limit : float
        |u| limit of the normalised spool command (1 for the plant).
    use_measured_supply : bool
        Use the measurement's supply/tank pressures when they are finite and Ps > Pr.
    force_error_weight : float
        Lyapunov weight w3 of V = ½·z2² + ½·w3·z3² [(m/s)²/N²] (w2 = 1). It sets the cross-term
        cancellation −θ̂1·z2/w3 in the step-2 law and the weight of φ3·z3 in τ. The seed's printed law
        uses w3 = 1, which with z3 in newtons lets the force error swamp τ; a physically balanced
        choice is w3 ≈ (θ1/κ)² with κ the force-loop rate [1/s].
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
    force_error_weight: float
    cylinders: dict[str, ArcCylinderModel]
    adapt: bool = True

    def validate(self):
        """Raise ValueError for non-positive gains/limits."""
        for name in ("k1", "k2", "k3", "coulomb_velocity", "min_pressure_drop", "command_limit",
                     "force_error_weight"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.cylinders:
            raise ValueError("cylinders must name at least one cylinder")


@dataclass
class ArcTerms:
    """Intermediate quantities of one ARC evaluation (for tests and diagnostics), SI units."""

    z1: float
    z2: float
    z3: float
    F_h: float
    F_hd: float
    F_hda: float
    dF_dx2: float
    F_hd_dot_c: float
    f_u: float
    f_v: float
    f_c: float
    u_raw: float
    phi2: list = field(default_factory=list)
    phi3: list = field(default_factory=list)


def arc_terms(p: ArcParams, m: ArcCylinderModel, theta, theta_dot, x, v, P1, P2, xr, vr, ar, Ps, Pr,
              jerk: float = 0.0) -> ArcTerms:
    """Evaluate the ARC law for one cylinder (pure function, no state change).

    Parameters
    ----------
    p, m : ArcParams, ArcCylinderModel
    theta, theta_dot : sequence of 6 float
        θ̂ and its rate of the previous tick (θ̂̇, used in Ḟ_hdc).
    x, v, P1, P2 : float
        Measured position [m], velocity [m/s], head/rod pressures [Pa].
    xr, vr, ar : float
        Reference position, velocity, acceleration [m, m/s, m/s²].
    Ps, Pr : float
        Supply and tank pressure [Pa].
    jerk : float
        Reference jerk [m/s³]; 0 in the controller (not available), exposed for tests.

    Returns
    -------
    ArcTerms (u_raw is the unsaturated valve command).

    Raises
    ------
    ValueError
        If a chamber volume is not positive at ``x``.
    """
    th1, th2, th3, th4, th5, th6 = theta
    d1, d2, d3, d4 = theta_dot[0], theta_dot[1], theta_dot[2], theta_dot[3]
    k1, k2, k3 = p.k1, p.k2, p.k3
    A1, A2 = m.head_area, m.rod_area
    V1 = m.head_volume_at_zero + A1 * x
    V2 = m.rod_volume_at_zero - A2 * x
    if not (V1 > 0.0 and V2 > 0.0):
        raise ValueError(f"chamber volume not positive at x = {x} m (V1 = {V1}, V2 = {V2})")
    k2m = k2 / m.theta_min[0]
    F_h = A1 * P1 - A2 * P2
    z1 = x - xr
    ev = v - vr
    z2 = ev + k1 * z1
    x2eq_dot = ar - k1 * ev
    Sf = math.tanh(v / p.coulomb_velocity)
    dSf = (1.0 - Sf * Sf) / p.coulomb_velocity
    F_hda = (th2 * v + th3 * Sf - th4 + x2eq_dot) / th1
    F_hd = F_hda - k2m * z2
    z3 = F_h - F_hd
    acc_hat = th1 * F_h - th2 * v - th3 * Sf + th4
    dF_dx2 = (th2 + th3 * dSf - k1) / th1 - k2m
    dF_dx1 = -k1 * k2m
    dF_dt = (jerk + k1 * ar) / th1 + k2m * (ar + k1 * vr)
    dF_dth = (-F_hda * d1 + v * d2 + Sf * d3 - d4) / th1
    F_hd_dot_c = dF_dt + dF_dx1 * v + dF_dx2 * acc_hat + dF_dth
    a1v, a2v = A1 / V1, A2 / V2
    f_v = (A1 * a1v + A2 * a2v) * v
    f_c = (a1v + a2v) * (P1 - P2)
    w3 = p.force_error_weight
    num = (th5 * f_v + th6 * f_c + F_hd_dot_c - th1 * z2 / w3) / th5 - k3 * z3 / m.theta_min[4]
    dpmin = p.min_pressure_drop
    if num >= 0.0:
        dp1, dp2 = Ps - P1, P2 - Pr
    else:
        dp1, dp2 = P1 - Pr, Ps - P2
    g1 = m.flow_gain_head * math.sqrt(dp1 if dp1 > dpmin else dpmin)
    g2 = m.flow_gain_rod * math.sqrt(dp2 if dp2 > dpmin else dpmin)
    f_u = a1v * g1 + a2v * g2
    u_raw = num / f_u
    return ArcTerms(z1=z1, z2=z2, z3=z3, F_h=F_h, F_hd=F_hd, F_hda=F_hda, dF_dx2=dF_dx2,
                    F_hd_dot_c=F_hd_dot_c, f_u=f_u, f_v=f_v, f_c=f_c, u_raw=u_raw,
                    phi2=[F_hda, -v, -Sf, 1.0, 0.0, 0.0],
                    phi3=[z2 / w3 - dF_dx2 * F_h, dF_dx2 * v, dF_dx2 * Sf, -dF_dx2, 0.0, -f_c])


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
    names, kind (``"arc"`` or ``"drc"``), mode (``"spool"``), parameter_names, theta (n×6 copy).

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
        """Current θ̂, shape (n, 6)."""
        return np.array(self._theta, dtype=float)

    def load_force_estimate(self) -> np.ndarray:
        """F̂_dn = θ̂4/θ̂1 per cylinder [N]."""
        return np.array([t[3] / t[0] for t in self._theta])

    def reset(self, meas=None) -> None:
        """Restore θ̂ = θ̂(0) and zero θ̂̇ (``meas`` is accepted for interface symmetry, unused)."""
        self._theta = [list(m.theta_initial) for m in self._models]
        self._theta_dot = [[0.0] * N_THETA for _ in self._models]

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
            ``ok=False`` and a ``status`` text; θ̂ is then left unchanged.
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
        cmd, sat, e, ev = [0.0] * n, [False] * n, [0.0] * n, [0.0] * n
        new_theta, new_dot = [], []
        for i, m in enumerate(self._models):
            Ps, Pr = (Ps_meas, Pr_meas) if measured_ok else (m.supply_pressure, m.tank_pressure)
            th = self._theta[i]
            try:
                t = arc_terms(p, m, th, self._theta_dot[i], x[i], v[i], P1[i], P2[i],
                              xr[i], vr[i], ar[i], Ps, Pr)
            except (ValueError, ZeroDivisionError, OverflowError) as exc:
                return neutral_output(n, self.mode, f"{self.names[i]}: {exc}", self.parameter_names,
                                      self._theta)
            u = t.u_raw
            if not math.isfinite(u):
                return neutral_output(n, self.mode, f"{self.names[i]}: non-finite valve command",
                                      self.parameter_names, self._theta)
            s = not (-lim <= u <= lim)
            if s:
                u = lim if u > 0 else -lim
            cmd[i], sat[i], e[i], ev[i] = u, s, t.z1, v[i] - vr[i]
            if p.adapt and not s:
                phi3 = t.phi3
                phi3[4] = t.f_u * u - t.f_v
                z2, z3 = t.z2, p.force_error_weight * t.z3
                th_new, dot = [], []
                for j in range(N_THETA):
                    tau = t.phi2[j] * z2 + phi3[j] * z3
                    val = th[j] + dt * m.adaptation_rate[j] * tau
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
