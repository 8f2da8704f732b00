"""Valve-controlled single-rod cylinder: the "true" plant of the single-cylinder rig (seed eqs 4.1–4.5).

State s = (x, ẋ, P1, P2, xv, ẋv): rod extension from fully retracted [m], its velocity [m/s], head and rod
chamber pressures [Pa], normalised spool position [-] and its rate [1/s].

    m·ẍ  = A1·P1 − A2·P2 − b·ẋ − Fc·tanh(ẋ/vc) + F_load + F_ext(t) + F_stop(x, ẋ)
    Ṗ1   = βe/V1(x)·( Q1 − A1·ẋ − Ci·(P1 − P2) − Q_relief(P1) )      V1 = V01 + A1·x
    Ṗ2   = βe/V2(x)·(−Q2 + A2·ẋ + Ci·(P1 − P2) − Q_relief(P2) )      V2 = V02 + A2·(L − x)
    ẍv   = ω²·(sat(u) − xv) − 2ζω·ẋv          (or xv = sat(u) when spool dynamics are disabled)

with the critical-centre 4/3 valve and its spool-sign switch (seed eq 4.4, arc.md §1.3), e = opening(xv):

    e ≥ 0:  Q1 = kq1·e·√(Ps − P1),   Q2 = kq2·e·√(P2 − Pr)
    e < 0:  Q1 = kq1·e·√(P1 − Pr),   Q2 = kq2·e·√(Ps − P2)

(√ is the smooth signed root of :func:`ehm.plant.valve.signed_sqrt`; Q1 into the head, Q2 out of the rod
side.) Pressure limits: a relief valve per chamber opens linearly from ``relief_pressure −
relief_override``; the pressure states are kept inside [cavitation_pressure, relief_pressure] by a
projection (derivative pointing outwards is zeroed at a bound, and the state is clamped after every
substep — the cavitation treatment of Hopsan). End stops are a stiff one-sided spring-damper.

Sign convention: forces that push the rod out are positive (F_load = −m·g for a mass lifted vertically).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ehm.kinematics.geometry import CylinderGeometry
from ehm.plant.force_profile import ForceProfile
from ehm.plant.integrators import rk4_steps6
from ehm.plant.chamber import chamber_pressure_rates, end_stop_force
from ehm.plant.valve import SpoolDynamicsParams, effective_opening, signed_sqrt
from ehm.signals import CylinderMeasurement


# ---------------------------------------------------------------------------------------------- params
@dataclass(frozen=True)
class CylinderValveParams:
    """Proportional 4/3 critical-centre valve of the rig.

    kq1, kq2: flow gains of the head-side (P→A / A→T) and rod-side (B→T / P→B) edges at full opening
    u = 1 [m³/(s·√Pa)]. supply_pressure Ps and tank_pressure Pr [Pa] (Ps > Pr ≥ 0).
    sqrt_regularisation: δ of the smooth √ [Pa] (> 0). overlap: symmetric spool overlap as a fraction of
    travel in [0, 1) (0 = critical centre, no deadband). spool: second-order spool dynamics/saturation.
    """

    kq1: float
    kq2: float
    supply_pressure: float
    tank_pressure: float = 0.0
    sqrt_regularisation: float = 3.0e5
    overlap: float = 0.0
    spool: SpoolDynamicsParams = field(default_factory=SpoolDynamicsParams)

    def validate(self) -> None:
        if not (self.kq1 > 0 and self.kq2 > 0):
            raise ValueError(f"kq1, kq2 must be > 0, got {self.kq1}, {self.kq2}")
        if not (self.supply_pressure > self.tank_pressure >= 0):
            raise ValueError(f"need supply_pressure > tank_pressure >= 0, got {self.supply_pressure}, "
                             f"{self.tank_pressure}")
        if not self.sqrt_regularisation > 0:
            raise ValueError(f"sqrt_regularisation must be > 0 Pa, got {self.sqrt_regularisation}")
        if not 0 <= self.overlap < 1:
            raise ValueError(f"overlap must be in [0, 1), got {self.overlap}")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class EndStopParams:
    """Stiff one-sided spring-damper at x < 0 and x > stroke. stiffness [N/m], damping [N·s/m] (≥ 0)."""

    enabled: bool = True
    stiffness: float = 1.0e8
    damping: float = 1.0e5

    def validate(self) -> None:
        if self.stiffness < 0 or self.damping < 0:
            raise ValueError(f"end-stop stiffness/damping must be >= 0, got {self.stiffness}, {self.damping}")
        if self.enabled and self.stiffness == 0:
            raise ValueError("enabled end stops need stiffness > 0")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class PressureLimitParams:
    """Cavitation floor and relief valves (one per chamber, to tank).

    enabled: if false neither the relief flow nor the bounds are applied (pure ODE of eqs 4.1–4.5).
    cavitation_pressure: lower bound of chamber pressures [Pa] (≥ 0). relief_pressure: upper bound [Pa].
    relief_override: the relief starts to open at relief_pressure − relief_override [Pa] (> 0).
    relief_gain: relief flow per Pa above cracking [m³/(s·Pa)] (≥ 0). Keep βe·gain/V0·h < ~2 for the
    explicit substep h (checked by :meth:`ValveControlledCylinder.stability_report`).
    """

    enabled: bool = True
    cavitation_pressure: float = 0.0
    relief_pressure: float = 16.0e6
    relief_override: float = 1.0e6
    relief_gain: float = 5.0e-10

    def validate(self) -> None:
        if self.cavitation_pressure < 0:
            raise ValueError(f"cavitation_pressure must be >= 0 Pa, got {self.cavitation_pressure}")
        if not self.relief_pressure > self.cavitation_pressure:
            raise ValueError("relief_pressure must exceed cavitation_pressure")
        if not 0 < self.relief_override < self.relief_pressure - self.cavitation_pressure:
            raise ValueError(f"relief_override must be in (0, relief − cavitation), got {self.relief_override}")
        if self.relief_gain < 0:
            raise ValueError(f"relief_gain must be >= 0, got {self.relief_gain}")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class SensorParams:
    """Sensor non-idealities (0 switches each off). Gaussian noise std: position [m], velocity [m/s],
    pressure [Pa]; quantisation steps: position [m], pressure [Pa] (applied after the noise)."""

    position_noise: float = 0.0
    velocity_noise: float = 0.0
    pressure_noise: float = 0.0
    position_quantisation: float = 0.0
    pressure_quantisation: float = 0.0

    def validate(self) -> None:
        for f in ("position_noise", "velocity_noise", "pressure_noise", "position_quantisation",
                  "pressure_quantisation"):
            if getattr(self, f) < 0:
                raise ValueError(f"{f} must be >= 0, got {getattr(self, f)}")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class CylinderPlantParams:
    """The "true" single-cylinder machine (independent of any controller's nominal model).

    geometry: bore/rod/stroke [m]. dead_volume_head/rod: chamber + line volume at the stroke end where
    that chamber is smallest [m³] (> 0). bulk_modulus βe [Pa]. leakage Ci: internal cross-piston
    leakage [m³/(s·Pa)] (≥ 0). mass: moving mass m [kg]. viscous_friction b [N·s/m]. coulomb_friction Fc
    [N] with smoothing velocity coulomb_velocity vc [m/s] (Fc·tanh(ẋ/vc)). constant_load F_load [N]
    (positive pushes out; −m·g for a vertically lifted mass). valve, end_stops, pressure_limits, sensors:
    see their classes. substeps: fixed RK4 substeps per call of ``step`` (≥ 1).
    """

    geometry: CylinderGeometry
    dead_volume_head: float
    dead_volume_rod: float
    bulk_modulus: float
    mass: float
    valve: CylinderValveParams
    leakage: float = 0.0
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    coulomb_velocity: float = 1.0e-3
    constant_load: float = 0.0
    end_stops: EndStopParams = field(default_factory=EndStopParams)
    pressure_limits: PressureLimitParams = field(default_factory=PressureLimitParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    substeps: int = 1

    def validate(self) -> None:
        if not (self.dead_volume_head > 0 and self.dead_volume_rod > 0):
            raise ValueError("dead volumes must be > 0 m³ (they bound the hydraulic stiffness)")
        if not self.bulk_modulus > 0:
            raise ValueError(f"bulk_modulus must be > 0 Pa, got {self.bulk_modulus}")
        if not self.mass > 0:
            raise ValueError(f"mass must be > 0 kg, got {self.mass}")
        if self.leakage < 0 or self.viscous_friction < 0 or self.coulomb_friction < 0:
            raise ValueError("leakage, viscous_friction and coulomb_friction must be >= 0")
        if not self.coulomb_velocity > 0:
            raise ValueError(f"coulomb_velocity must be > 0 m/s, got {self.coulomb_velocity}")
        if not math.isfinite(self.constant_load):
            raise ValueError("constant_load must be finite")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps}")
        pl = self.pressure_limits
        if pl.enabled and pl.relief_pressure <= self.valve.supply_pressure:
            raise ValueError("relief_pressure must exceed supply_pressure")

    def __post_init__(self):
        self.validate()


# ---------------------------------------------------------------------------------------------- state
@dataclass(frozen=True)
class CylinderState:
    """Noise-free plant state at ``time`` [s]: x [m], ẋ [m/s], P1/P2 [Pa], spool xv [-] and ẋv [1/s],
    port flows Q1 (into head) / Q2 (out of rod side) [m³/s], hydraulic force A1·P1 − A2·P2 [N],
    external force (profile + constant load) [N]."""

    time: float
    position: float
    velocity: float
    head_pressure: float
    rod_pressure: float
    spool_position: float
    spool_velocity: float
    head_flow: float
    rod_flow: float
    hydraulic_force: float
    external_force: float


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


def ns_of(seconds: float, allow_zero: bool = False) -> int:
    """Time [s] as integer nanoseconds (the plant clock; sums of periods stay exact)."""
    ns = int(round(seconds * 1e9))
    if ns < 0 or (ns == 0 and not allow_zero):
        raise ValueError(f"time step must be at least 1 ns, got {seconds} s")
    return ns


def validate_step_inputs(command, n: int, dt: float) -> np.ndarray:
    """Check a step command (n,) and period dt [s]; return the command as a float array.

    Raises
    ------
    ValueError
        Wrong length, non-finite entries, or dt not a finite positive number.
    """
    u = np.asarray(command, dtype=float).reshape(-1)
    if u.size != n:
        raise ValueError(f"command must have {n} entries, got {u.size}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"command must be finite, got {u}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
    return u


# ---------------------------------------------------------------------------------------------- plant
class ValveControlledCylinder:
    """Simulated proportional-valve-controlled single-rod cylinder (command mode "spool").

    Parameters
    ----------
    params : CylinderPlantParams
        The true machine (load with ``ehm.config.load(CylinderPlantParams, path, section="plant")``).
    force_profile : ForceProfile, optional
        External rod force F_ext(t) [N] (positive pushes out), added to ``params.constant_load``.
    seed : int
        Seed of the sensor-noise RNG (measurements are reproducible for equal seeds and call sequences).

    Notes
    -----
    ``step(u, dt)`` holds the command over the period (zero-order hold) and integrates the ODE of the
    module docstring with ``params.substeps`` fixed RK4 steps; identical inputs give bit-identical states.
    The clock counts integer nanoseconds (dt is rounded to 1 ns), so 2000 steps of 1 ms end at exactly 2 s.
    Commands outside [-saturation, saturation] are clipped (not an error); NaN/inf raise ValueError.
    """

    names = ("cylinder",)
    command_mode = "spool"

    def __init__(self, params: CylinderPlantParams, force_profile: ForceProfile | None = None, seed: int = 0):
        if not isinstance(params, CylinderPlantParams):
            raise TypeError(f"params must be CylinderPlantParams, got {type(params).__name__}")
        if force_profile is not None and not callable(force_profile):
            raise TypeError("force_profile must be a ForceProfile (callable t -> N) or None")
        self.params = params
        self.force_profile = force_profile
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._u = 0.0
        self.time = 0.0
        self._y = (0.0,) * 6
        self._ucell = [0.0]
        self._rhs = self._build_rhs(self._ucell)
        self.reset(0.5 * params.geometry.stroke)

    # ------------------------------------------------------------------ model
    def make_rhs(self, u: float):
        """Right-hand side ``rhs(t, s) -> ṡ`` for a held spool command u [-] (shared with the Radau tests)."""
        return self._build_rhs([float(u)])

    def _build_rhs(self, ucell: list):
        """The rhs closure reading the held command from ``ucell[0]`` (the plant reuses one closure)."""
        p = self.params
        g = p.geometry
        v = p.valve
        sp = v.spool
        pl = p.pressure_limits
        es = p.end_stops
        A1, A2, L = g.head_area, g.rod_area, g.stroke
        V01, V02 = p.dead_volume_head, p.dead_volume_rod
        beta, Ci, m_inv = p.bulk_modulus, p.leakage, 1.0 / p.mass
        b, Fc, vc_inv, Fl = p.viscous_friction, p.coulomb_friction, 1.0 / p.coulomb_velocity, p.constant_load
        kq1, kq2, Ps, Pr = v.kq1, v.kq2, v.supply_pressure, v.tank_pressure
        dlt = v.sqrt_regularisation
        ssqrt = signed_sqrt
        ov = v.overlap
        ov_scale = 1.0 / (1.0 - ov)
        sat = sp.saturation
        spool_dyn = sp.enabled
        w2 = sp.natural_frequency ** 2
        zw2 = 2.0 * sp.damping * sp.natural_frequency
        lim = pl.enabled
        pmin, pmax = pl.cavitation_pressure, pl.relief_pressure
        pcrack, krel = pl.relief_pressure - pl.relief_override, pl.relief_gain
        stops = es.enabled
        kes, ces = es.stiffness, es.damping
        fp = self.force_profile
        tanh = math.tanh
        end_stop, chamber_rates = end_stop_force, chamber_pressure_rates

        def rhs(t, s):
            x, xd, p1, p2, xv, xvd = s
            usat = ucell[0]
            usat = -sat if usat < -sat else (sat if usat > sat else usat)
            # spool
            if spool_dyn:
                dxv = xvd
                dxvd = w2 * (usat - xv) - zw2 * xvd
                xm = -1.0 if xv < -1.0 else (1.0 if xv > 1.0 else xv)
            else:
                dxv = 0.0
                dxvd = 0.0
                xm = usat
            if ov > 0.0:
                e = (xm - ov) * ov_scale if xm > ov else ((xm + ov) * ov_scale if xm < -ov else 0.0)
            else:
                e = xm
            # valve flows with spool-sign switch (signed, smooth √)
            if e >= 0.0:
                dpa = Ps - p1
                dpb = p2 - Pr
            else:
                dpa = p1 - Pr
                dpb = Ps - p2
            q1 = kq1 * e * ssqrt(dpa, dlt)
            q2 = kq2 * e * ssqrt(dpb, dlt)
            # forces
            f = A1 * p1 - A2 * p2 - b * xd - Fc * tanh(xd * vc_inv) + Fl
            if fp is not None:
                f += fp(t)
            if stops:
                f += end_stop(x, xd, L, kes, ces)
            dp1, dp2 = chamber_rates(p1, p2, x, xd, q1, q2, A1, A2, L, V01, V02, Ci, beta, lim, pmin, pmax,
                                     pcrack, krel)
            return (xd, f * m_inv, dp1, dp2, dxv, dxvd)

        return rhs

    def project(self, s):
        """Clamp the pressure states into [cavitation_pressure, relief_pressure] (identity inside)."""
        pl = self.params.pressure_limits
        if not pl.enabled:
            return s
        x, xd, p1, p2, xv, xvd = s
        lo, hi = pl.cavitation_pressure, pl.relief_pressure
        if lo <= p1 <= hi and lo <= p2 <= hi:
            return s
        return (x, xd, _clip(p1, lo, hi), _clip(p2, lo, hi), xv, xvd)

    def flows(self, s=None, u: float | None = None) -> tuple[float, float]:
        """Valve port flows (Q1 into head, Q2 out of rod side) [m³/s] at state s (default: current)."""
        s = self._y if s is None else s
        u = self._u if u is None else u
        p = self.params
        v = p.valve
        xm = _clip(s[4], -1.0, 1.0) if v.spool.enabled else _clip(u, -v.spool.saturation, v.spool.saturation)
        e = effective_opening(xm, v.overlap)
        d = v.sqrt_regularisation
        if e >= 0.0:
            return (v.kq1 * e * signed_sqrt(v.supply_pressure - s[2], d),
                    v.kq2 * e * signed_sqrt(s[3] - v.tank_pressure, d))
        return (v.kq1 * e * signed_sqrt(s[2] - v.tank_pressure, d),
                v.kq2 * e * signed_sqrt(v.supply_pressure - s[3], d))

    # ------------------------------------------------------------------ API
    def equilibrium_pressures(self, load_force: float) -> tuple[float, float]:
        """Static chamber pressures (P1, P2) [Pa] that hold ``load_force`` [N] with the spool centred.

        With internal leakage the only stationary state is P1 = P2 = −F/(A1 − A2); without leakage (or if
        that is outside the pressure bounds) the limit of slow extension through the matched valve,
        kq1²(Ps − P1)/(kq2²(P2 − Pr)) = (A1/A2)², is used. Both satisfy A1·P1 − A2·P2 = −F; the result is
        clamped into the admissible pressure range.
        """
        p = self.params
        A1, A2 = p.geometry.head_area, p.geometry.rod_area
        v = p.valve
        pl = p.pressure_limits
        lo, hi = (pl.cavitation_pressure, pl.relief_pressure) if pl.enabled else (0.0, math.inf)
        if p.leakage > 0:
            pe = -load_force / (A1 - A2)
            if lo <= pe <= hi:
                return pe, pe
        r = (A1 * v.kq2 / (A2 * v.kq1)) ** 2
        p2 = (A1 * v.supply_pressure + A1 * r * v.tank_pressure + load_force) / (A1 * r + A2)
        p2 = _clip(p2, lo, hi)
        p1 = _clip((A2 * p2 - load_force) / A1, lo, hi)
        return p1, p2

    def reset(self, position: float, velocity: float = 0.0) -> None:
        """Restart at t = 0 with rod extension ``position`` [m] and ``velocity`` [m/s], the spool centred,
        the pressures in static equilibrium with the load at t = 0, and the noise RNG re-seeded.

        Raises
        ------
        ValueError
            Non-finite values or a position outside [0, stroke].
        """
        position, velocity = float(position), float(velocity)
        if not (math.isfinite(position) and math.isfinite(velocity)):
            raise ValueError(f"position/velocity must be finite, got {position}, {velocity}")
        if not 0.0 <= position <= self.params.geometry.stroke:
            raise ValueError(f"position must be in [0, {self.params.geometry.stroke}] m, got {position}")
        self.time = 0.0
        self._time_ns = 0
        self._u = 0.0
        self._rng = np.random.default_rng(self._seed)
        p1, p2 = self.equilibrium_pressures(self.params.constant_load + self._profile(0.0))
        self._y = (position, velocity, p1, p2, 0.0, 0.0)

    def set_state(self, state: tuple, time: float = 0.0) -> None:
        """Set the raw state (x, ẋ, P1, P2, xv, ẋv) and time [s] (tests, scenario restarts)."""
        s = tuple(float(v) for v in state)
        if len(s) != 6 or not all(math.isfinite(v) for v in s):
            raise ValueError(f"state must be 6 finite numbers, got {state}")
        self._y = s
        self._time_ns = ns_of(time, allow_zero=True)
        self.time = self._time_ns * 1e-9

    def _profile(self, t: float) -> float:
        return 0.0 if self.force_profile is None else float(self.force_profile(t))

    def step(self, command, dt: float) -> None:
        """Advance by one control period ``dt`` [s] holding ``command`` (shape (1,), normalised spool).

        Raises
        ------
        ValueError
            For a wrong length, NaN/inf command or a non-positive dt.
        FloatingPointError
            If the state became non-finite (substep far too large for the configured stiffness).
        """
        u = validate_step_inputs(command, 1, dt)
        self._u = float(u[0])
        n = self.params.substeps
        dt_ns = ns_of(dt)
        h = dt_ns * 1e-9 / n
        self._ucell[0] = self._u
        _, y = rk4_steps6(self._rhs, self.time, self._y, h, n, self.project)
        if not all(math.isfinite(v) for v in y):
            raise FloatingPointError(f"cylinder state became non-finite at t = {self.time} s; reduce dt/substeps")
        self._y = y
        self._time_ns += dt_ns
        self.time = self._time_ns * 1e-9

    def external_force(self) -> float:
        """Force profile + constant load [N] at the current time (positive pushes the rod out)."""
        return self.params.constant_load + self._profile(self.time)

    def true_state(self) -> CylinderState:
        """Noise-free state at the current time (see :class:`CylinderState`)."""
        x, xd, p1, p2, xv, xvd = self._y
        q1, q2 = self.flows()
        g = self.params.geometry
        sp = self.params.valve.spool
        spool = xv if sp.enabled else _clip(self._u, -sp.saturation, sp.saturation)
        return CylinderState(self.time, x, xd, p1, p2, spool, xvd, q1, q2, g.head_area * p1 - g.rod_area * p2,
                             self.external_force())

    @property
    def state(self) -> tuple:
        """Raw state tuple (x, ẋ, P1, P2, xv, ẋv)."""
        return self._y

    def measure(self) -> CylinderMeasurement:
        """Sensor readings (noise and quantisation per ``params.sensors``, seeded RNG)."""
        st = self.true_state()
        sn = self.params.sensors
        x, xd, p1, p2 = st.position, st.velocity, st.head_pressure, st.rod_pressure
        if sn.position_noise > 0:
            x += sn.position_noise * self._rng.standard_normal()
        if sn.velocity_noise > 0:
            xd += sn.velocity_noise * self._rng.standard_normal()
        if sn.pressure_noise > 0:
            p1 += sn.pressure_noise * self._rng.standard_normal()
            p2 += sn.pressure_noise * self._rng.standard_normal()
        if sn.position_quantisation > 0:
            x = round(x / sn.position_quantisation) * sn.position_quantisation
        if sn.pressure_quantisation > 0:
            q = sn.pressure_quantisation
            p1, p2 = round(p1 / q) * q, round(p2 / q) * q
        v = self.params.valve
        return CylinderMeasurement(position=[x], velocity=[xd], head_pressure=[p1], rod_pressure=[p2],
                                   head_flow=[st.head_flow], rod_flow=[st.rod_flow],
                                   supply_pressure=v.supply_pressure, tank_pressure=v.tank_pressure,
                                   pump_flow=max(st.head_flow, 0.0) + max(-st.rod_flow, 0.0))

    def stability_report(self, dt: float) -> dict:
        """Products λ·h of the fastest linearised modes with the substep h = dt/substeps [-].

        Keys: "hydraulic" (ωh at the stiffest stroke end), "valve" (flow-pressure slope at Δp → 0),
        "relief", "end_stop", "spool". Classical RK4 is stable for |λh| ≲ 2.8 (real) / 2.8 (imaginary).
        """
        p = self.params
        h = dt / p.substeps
        A1, A2 = p.geometry.head_area, p.geometry.rod_area
        V1, V2 = p.dead_volume_head, p.dead_volume_rod
        L = p.geometry.stroke
        wh = max(math.sqrt(p.bulk_modulus / p.mass * (A1 ** 2 / (V1 + A1 * x) + A2 ** 2 / (V2 + A2 * (L - x))))
                 for x in (0.0, L))
        kq = max(p.valve.kq1, p.valve.kq2)
        valve = p.bulk_modulus / min(V1, V2) * kq * 1.25 / math.sqrt(p.valve.sqrt_regularisation)
        relief = p.bulk_modulus / min(V1, V2) * p.pressure_limits.relief_gain if p.pressure_limits.enabled else 0.0
        es = math.sqrt(p.end_stops.stiffness / p.mass) + p.end_stops.damping / p.mass if p.end_stops.enabled else 0.0
        spool = p.valve.spool.natural_frequency * (1 + p.valve.spool.damping) if p.valve.spool.enabled else 0.0
        return {"hydraulic": wh * h, "valve": valve * h, "relief": relief * h, "end_stop": es * h,
                "spool": spool * h}
