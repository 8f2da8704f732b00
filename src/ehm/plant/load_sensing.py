"""Load-sensing (LS) hydraulics with upstream pressure compensators and a variable pump (seed §5.1).

n sections (one per cylinder), each a proportional spool with an upstream 2-way compensator in front of
its meter-in edge, feed single-rod cylinders; one variable LS pump supplies all of them.

Per section i (state p_head, p_rod [Pa], spool xv [-] and ẋv [1/s], compensator throttle drop s [Pa]):

- spool: ẍv = ω²(sat(u) − xv) − 2ζω·ẋv (or xv = sat(u)); e = opening(xv) with overlap.
- meter-in (e > 0: P→A into the head; e < 0: P→B into the rod side), p_load = pressure of that chamber:
  ``Q_in = K_in·|e|·√max(p_s − p_load − s, 0)`` with K_in = Q_nom_in/√Δp_c, where the compensator
  throttles s → w·(p_s − p_load − Δp_c)⁺ with lag τ_c (``τ_c·ṡ = target − s``; with τ_c = 0 the edge
  drop is simply min(p_s − p_load, Δp_c)); w = min(1, |e|/signal_band) engages it as the spool opens.
  While the margin suffices the edge sees Δp_c and Q_in = Q_nom_in·|e| independent of the load; when it
  does not (s → 0) the flow falls back to K_in·|e|·√(p_s − p_load). A load-holding check valve blocks
  reverse flow.
- meter-out (not compensated): ``Q_out = K_out·|e|·√(p_out − p_T)``, K_out = Q_nom_out/√Δp_out.
- chambers, leakage, relief valves, cavitation floor, friction and end stops as in
  :mod:`ehm.plant.cylinder`.

Pump (state p_p): the LS signal is p_LS = max_i (p_T + w_i·(p_load,i − p_T)) (p_T with all spools closed),
the pump regulates towards p_set = min(p_LS + margin, max_pressure) with lag τ_p (``τ_p·ṗ_p = p_set − p_p``).
Its flow is limited to ``max_flow``: if the sections would draw more at p_p, the supply pressure p_s is
the lower pressure at which Σ Q_in(p_s) = max_flow (found by bisection). Because the flow of each section
rises with p_s − p_load, the lightest loads get their full compensated flow first and the heaviest load
is starved — the behaviour of real upstream compensators under pump saturation (unlike post-compensated
LUDV valves, which reduce all flows proportionally).

Command mapping for mode "flow": the commanded flow Q_cmd [m³/s] (> 0 extends) gives the spool
u = sign(Q)·(overlap + (1 − overlap)·|Q|/Q_nom_in) through the compensated meter-in edge.

Downstream (post-) compensators (``compensator.kind: downstream``, seed §4.2's second form, LUDV / flow
sharing): every section's compensator sits behind its meter-in edge and is set by the common LS signal, so
every meter-in edge sees the same drop ``Δp_e = min(p_s − p_LS, Δp_c, p_s − p_load,i)`` (Δp_c: the edge's
rated drop, the part of the pump margin left after line and compensator losses) and
``Q_in,i = K_in·|e_i|·√Δp_e`` — set by the spool regardless of the section's own load pressure while the
pump keeps p_s − p_LS ≥ Δp_c. When the pump saturates, Δp_e falls for all sections alike and every flow is
scaled by the same factor √(Δp_e/Δp_c) (flow sharing: the velocity ratios are kept, no section stalls).
The compensators are ideal (no lag: the throttle state s stays 0). The valve input of such a section is
the actuator velocity (command mode "velocity"): ``v_cmd`` [m/s] (> 0 extends) gives
u = sign(v)·(overlap + (1 − overlap)·|v|·A/Q_nom_in), A = A_head for v > 0 and A_rod otherwise (the
valve electronics' calibration with the cylinder's areas).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from ehm.jit import check_backend
from ehm.kinematics.geometry import CylinderGeometry
from ehm.plant.chamber import chamber_pressure_rates, end_stop_force
from ehm.plant.cylinder import EndStopParams, PressureLimitParams, SensorParams
from ehm.plant.valve import SpoolDynamicsParams, signed_sqrt

#: Bisection iterations for the saturated supply pressure (2^-60 of the bracket: below 1e-9 Pa).
_BISECTION_ITERATIONS = 60
#: Bracket width [Pa] at which the bisection stops.
_BISECTION_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PumpParams:
    """Variable-displacement LS pump with pressure cut-off.

    max_flow [m³/s] (> 0); margin: Δp_margin above the highest LS pressure [Pa] (> 0, also the stand-by
    pressure); max_pressure: pressure cut-off [Pa]; lag: controller time constant τ_p [s] (≥ 0, 0 = ideal).
    """

    max_flow: float
    margin: float
    max_pressure: float
    lag: float = 0.0

    def validate(self) -> None:
        if not (self.max_flow > 0 and self.margin > 0 and self.max_pressure > self.margin):
            raise ValueError("need max_flow > 0, margin > 0 and max_pressure > margin")
        if self.lag < 0:
            raise ValueError(f"lag must be >= 0 s, got {self.lag}")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class CompensatorParams:
    """Pressure compensators: pressure_drop Δp_c held across the meter-in edge [Pa] (> 0),
    lag τ_c [s] (≥ 0, 0 = ideal; upstream only) and signal_band [-] in (0, 1): over the first
    ``signal_band`` of spool opening the section's LS signal and its compensator engage gradually (weight
    w = min(1, |e|/band)), which keeps the model continuous when a spool passes through centre.
    kind: "upstream" (pre-compensators, command mode "flow", the seed's M4-12 block) or "downstream"
    (post-compensators / flow sharing, command mode "velocity"; see the module docstring). Δp_c must be
    below the pump margin for the flow to be load-independent (a downstream circuit checks it).
    """

    pressure_drop: float
    lag: float = 0.0
    signal_band: float = 0.01
    kind: str = "upstream"

    def validate(self) -> None:
        if self.kind not in ("upstream", "downstream"):
            raise ValueError(f"compensator kind must be 'upstream' or 'downstream', got {self.kind!r}")
        if not self.pressure_drop > 0:
            raise ValueError(f"pressure_drop must be > 0 Pa, got {self.pressure_drop}")
        if not 0 < self.signal_band < 1:
            raise ValueError(f"signal_band must be in (0, 1), got {self.signal_band}")
        if self.lag < 0:
            raise ValueError(f"lag must be >= 0 s, got {self.lag}")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class SectionParams:
    """One valve section and the hydraulic data of its cylinder.

    name: cylinder name. nominal_flow_head / nominal_flow_rod: compensated meter-in flow at full spool
    into the head (P→A) / rod side (P→B) [m³/s]. nominal_flow_head_out / nominal_flow_rod_out: meter-out
    flow A→T / B→T at full spool and ``meter_out_rated_drop`` [m³/s, Pa]. overlap: fraction of travel in
    [0, 1). spool: spool dynamics. dead_volume_head/rod [m³] (> 0), leakage [m³/(s·Pa)], viscous_friction
    [N·s/m], coulomb_friction [N], coulomb_velocity [m/s]: as in :class:`CylinderPlantParams`.
    """

    name: str
    nominal_flow_head: float
    nominal_flow_rod: float
    nominal_flow_head_out: float
    nominal_flow_rod_out: float
    meter_out_rated_drop: float
    dead_volume_head: float
    dead_volume_rod: float
    overlap: float = 0.0
    spool: SpoolDynamicsParams = field(default_factory=SpoolDynamicsParams)
    leakage: float = 0.0
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    coulomb_velocity: float = 1.0e-3

    def validate(self) -> None:
        for f in ("nominal_flow_head", "nominal_flow_rod", "nominal_flow_head_out", "nominal_flow_rod_out",
                  "meter_out_rated_drop", "dead_volume_head", "dead_volume_rod", "coulomb_velocity"):
            if not getattr(self, f) > 0:
                raise ValueError(f"{f} must be > 0, got {getattr(self, f)}")
        if not 0 <= self.overlap < 1:
            raise ValueError(f"overlap must be in [0, 1), got {self.overlap}")
        if self.leakage < 0 or self.viscous_friction < 0 or self.coulomb_friction < 0:
            raise ValueError("leakage and friction must be >= 0")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class LoadSensingParams:
    """The LS circuit: pump, compensators, sections (in cylinder order), fluid and limits.

    bulk_modulus βe [Pa]; tank_pressure p_T [Pa]; sqrt_regularisation δ [Pa] of the smooth √;
    end_stops / pressure_limits / sensors as for the single cylinder (applied to every cylinder);
    substeps: RK4 substeps per control period. backend: how the arm plant integrates — "python" (the
    reference model in plain floats), "numba" (the compiled transcription in :mod:`ehm.plant.arm_kernel`,
    same results, about 10× faster; an error if numba is missing) or "auto" (numba when importable).
    """

    pump: PumpParams
    compensator: CompensatorParams
    sections: tuple[SectionParams, ...]
    bulk_modulus: float
    tank_pressure: float = 0.0
    sqrt_regularisation: float = 3.0e5
    end_stops: EndStopParams = field(default_factory=EndStopParams)
    pressure_limits: PressureLimitParams = field(default_factory=PressureLimitParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    substeps: int = 1
    backend: str = "auto"

    def validate(self) -> None:
        check_backend(self.backend)
        if not self.sections:
            raise ValueError("at least one section is required")
        if len({s.name for s in self.sections}) != len(self.sections):
            raise ValueError("section names must be unique")
        if not self.bulk_modulus > 0:
            raise ValueError(f"bulk_modulus must be > 0, got {self.bulk_modulus}")
        if not self.tank_pressure >= 0:
            raise ValueError("tank_pressure must be >= 0")
        if not self.sqrt_regularisation > 0:
            raise ValueError("sqrt_regularisation must be > 0")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps}")
        if self.pressure_limits.enabled and self.pressure_limits.relief_pressure <= self.pump.max_pressure:
            raise ValueError("port relief_pressure must exceed the pump max_pressure")
        if self.compensator.kind == "downstream" and not self.compensator.pressure_drop < self.pump.margin:
            raise ValueError("downstream compensators need compensator.pressure_drop < pump.margin "
                             f"(got {self.compensator.pressure_drop} Pa >= {self.pump.margin} Pa)")

    def __post_init__(self):
        self.validate()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sections)


#: Number of hydraulic states per section: p_head, p_rod, xv, ẋv, s.
STATES_PER_SECTION = 5


class LoadSensingCircuit:
    """Right-hand side and algebraic operating point of the LS circuit for given cylinder motion.

    Parameters
    ----------
    params : LoadSensingParams
    cylinders : sequence of CylinderGeometry
        One per section, same order (areas A_head, A_rod [m²] and stroke [m]).

    The hydraulic state vector is ``(p_head, p_rod, xv, ẋv, s)`` per section followed by the pump
    pressure state p_p — ``5·n + 1`` floats.
    """

    def __init__(self, params: LoadSensingParams, cylinders: Sequence[CylinderGeometry]):
        if not isinstance(params, LoadSensingParams):
            raise TypeError(f"params must be LoadSensingParams, got {type(params).__name__}")
        cylinders = tuple(cylinders)
        if len(cylinders) != len(params.sections):
            raise ValueError(f"{len(params.sections)} sections but {len(cylinders)} cylinders")
        self.params = params
        self.cylinders = cylinders
        self.n = len(cylinders)
        self.n_states = STATES_PER_SECTION * self.n + 1
        #: "flow" (upstream compensators: Q [m³/s]) or "velocity" (downstream: v [m/s])
        self.command_mode = "velocity" if params.compensator.kind == "downstream" else "flow"
        dpc = params.compensator.pressure_drop
        self._kin = tuple((s.nominal_flow_head / math.sqrt(dpc), s.nominal_flow_rod / math.sqrt(dpc))
                          for s in params.sections)
        self._kout = tuple((s.nominal_flow_head_out / math.sqrt(s.meter_out_rated_drop),
                            s.nominal_flow_rod_out / math.sqrt(s.meter_out_rated_drop)) for s in params.sections)

    # -------------------------------------------------------------- commands
    def spool_commands(self, flows: Sequence[float]) -> tuple[float, ...]:
        """Spool commands u [-] for commanded flows [m³/s] (> 0 extends) via the compensated meter-in edge
        (overlap inverse included, clipped to ±saturation)."""
        out = []
        for q, s in zip(flows, self.params.sections):
            if q == 0.0:
                out.append(0.0)
                continue
            qn = s.nominal_flow_head if q > 0 else s.nominal_flow_rod
            mag = s.overlap + (1.0 - s.overlap) * abs(q) / qn
            mag = min(mag, s.spool.saturation)
            out.append(math.copysign(mag, q))
        return tuple(out)

    def spool_commands_velocity(self, velocities: Sequence[float]) -> tuple[float, ...]:
        """Spool commands u [-] for commanded actuator velocities v [m/s] (> 0 extends) of a downstream
        circuit: the flow Q = v·A (A = head area for v > 0, rod area otherwise) through
        :meth:`spool_commands`."""
        flows = [v * (c.head_area if v > 0.0 else c.rod_area) for v, c in zip(velocities, self.cylinders)]
        return self.spool_commands(flows)

    def commands_to_spool(self, command: Sequence[float]) -> tuple[float, ...]:
        """Spool commands u [-] for commands in this circuit's ``command_mode``."""
        if self.command_mode == "velocity":
            return self.spool_commands_velocity(command)
        return self.spool_commands(command)

    # -------------------------------------------------------------- initial state
    def static_pressures(self, i: int, force: float) -> tuple[float, float]:
        """Chamber pressures (p_head, p_rod) [Pa] giving the hydraulic force ``force`` [N] at rest.

        p_head = p_rod = F/(A_head − A_rod) (the only rest state with internal leakage) if that is at
        least the stand-by pressure p_T + margin; otherwise the less loaded chamber is set to the stand-by
        pressure and the other carries the force (so no chamber starts on the cavitation floor). Clamped
        to the relief pressure.
        """
        c = self.cylinders[i]
        A1, A2 = c.head_area, c.rod_area
        p = self.params
        base = p.tank_pressure + p.pump.margin
        hi = p.pressure_limits.relief_pressure if p.pressure_limits.enabled else math.inf
        pe = force / (A1 - A2)
        if base <= pe <= hi:
            return pe, pe
        if pe > hi:
            return hi, min(max((A1 * hi - force) / A2, 0.0), hi)
        # pe < base: the head side needs less than the base if it carries F with p_rod = base, or
        # the rod side must carry a pulling force
        p1 = (force + A2 * base) / A1
        if p1 >= base:
            return min(p1, hi), base
        return base, min((A1 * base - force) / A2, hi)

    def initial_state(self, forces: Sequence[float]) -> tuple:
        """Hydraulic state at rest holding cylinder forces F_i [N], spools centred, pump at stand-by."""
        h = []
        for i, f in enumerate(forces):
            p1, p2 = self.static_pressures(i, float(f))
            h += [p1, p2, 0.0, 0.0, 0.0]
        h.append(self.params.tank_pressure + self.params.pump.margin)
        return tuple(h)

    # -------------------------------------------------------------- rhs
    def make_rhs(self, u: Sequence[float]):
        """Build ``hyd(t, xs, vs, h, aux=False) -> (forces, dh)`` for held spool commands u (n,).

        xs, vs: cylinder positions [m] and velocities [m/s]; h: hydraulic state. Returns the cylinder
        forces [N] (hydraulic − friction + end stops; positive extends) and dh/dt. With ``aux=True`` a
        third item is returned: dict of head_flow, rod_flow (n,), supply_pressure, pump_flow,
        load_sensing_pressure (the operating point, for measurements).
        """
        usat = [max(-s.spool.saturation, min(s.spool.saturation, float(ui)))
                for s, ui in zip(self.params.sections, u)]
        return self.build_rhs(usat)

    def build_rhs(self, usat: list):
        """As :meth:`make_rhs` but reading the (already saturated) spool commands from the list ``usat``,
        which the caller may update in place between calls (no rebuild per control period)."""
        p = self.params
        n = self.n
        secs = p.sections
        pump = p.pump
        dpc = p.compensator.pressure_drop
        tau_c = p.compensator.lag
        down = p.compensator.kind == "downstream"
        band = p.compensator.signal_band
        tau_p = pump.lag
        qmax = pump.max_flow
        beta = p.bulk_modulus
        pt = p.tank_pressure
        dlt = p.sqrt_regularisation
        ssqrt = signed_sqrt
        pl = p.pressure_limits
        lim = pl.enabled
        pmin, pmax = pl.cavitation_pressure, pl.relief_pressure
        pcrack, krel = pl.relief_pressure - pl.relief_override, pl.relief_gain
        es = p.end_stops
        stops, kes, ces = es.enabled, es.stiffness, es.damping
        spool = [(s.spool.enabled, s.spool.natural_frequency ** 2, 2 * s.spool.damping * s.spool.natural_frequency)
                 for s in secs]
        ov = [s.overlap for s in secs]
        geo = [(c.head_area, c.rod_area, c.stroke) for c in self.cylinders]
        vols = [(s.dead_volume_head, s.dead_volume_rod) for s in secs]
        fric = [(s.leakage, s.viscous_friction, s.coulomb_friction, 1.0 / s.coulomb_velocity) for s in secs]
        kin, kout = self._kin, self._kout
        pmax_pump = pump.max_pressure
        margin = pump.margin
        tanh = math.tanh
        end_stop, chamber_rates = end_stop_force, chamber_pressure_rates
        rng = range(n)

        def hyd(t, xs, vs, h, aux=False):
            pp = h[-1]
            # spool openings, meter-in side, LS pressure
            opening = [0.0] * n
            weight = [0.0] * n
            pload = [0.0] * n
            kmi = [0.0] * n
            p_ls = pt
            for i in rng:
                j = 5 * i
                xv = h[j + 2]
                if spool[i][0]:
                    xm = -1.0 if xv < -1.0 else (1.0 if xv > 1.0 else xv)
                else:
                    xm = usat[i]
                o = ov[i]
                if o > 0.0:
                    e = (xm - o) / (1.0 - o) if xm > o else ((xm + o) / (1.0 - o) if xm < -o else 0.0)
                else:
                    e = xm
                opening[i] = e
                if e > 0.0:
                    pload[i] = h[j]
                    kmi[i] = kin[i][0] * e
                elif e < 0.0:
                    pload[i] = h[j + 1]
                    kmi[i] = -kin[i][1] * e
                a = e if e > 0.0 else -e
                w = 1.0 if a >= band else a / band
                weight[i] = w
                pli = pt + w * (pload[i] - pt)
                if pli > p_ls:
                    p_ls = pli
            p_set = p_ls + margin
            if p_set > pmax_pump:
                p_set = pmax_pump
            p_reg = p_set if tau_p == 0.0 else pp
            # compensator throttles s_i (lagged or ideal) and meter-in flows at a supply pressure ps
            if down:
                def q_in(i, ps):
                    dp = ps - p_ls
                    if dp > dpc:
                        dp = dpc
                    dq = ps - pload[i]
                    if dq < dp:
                        dp = dq
                    return kmi[i] * ssqrt(dp, dlt) if dp > 0.0 else 0.0
            elif tau_c == 0.0:
                def q_in(i, ps):
                    dp = ps - pload[i]
                    if dp > dpc:
                        dp = dpc
                    return kmi[i] * ssqrt(dp, dlt) if dp > 0.0 else 0.0
            else:
                def q_in(i, ps):
                    dp = ps - pload[i] - h[5 * i + 4]
                    return kmi[i] * ssqrt(dp, dlt) if dp > 0.0 else 0.0
            total = 0.0
            qreg = [0.0] * n
            for i in rng:
                if kmi[i] != 0.0:
                    qreg[i] = q_in(i, p_reg)
                    total += qreg[i]
            ps = p_reg
            saturated = False
            if total > qmax:
                lo, hi = pt, p_reg
                for _ in range(_BISECTION_ITERATIONS):
                    mid = 0.5 * (lo + hi)
                    tot = 0.0
                    for i in rng:
                        if kmi[i] != 0.0:
                            tot += q_in(i, mid)
                    if tot > qmax:
                        hi = mid
                    else:
                        lo = mid
                    if hi - lo <= _BISECTION_TOLERANCE:
                        break
                ps = lo
                saturated = True
            forces = [0.0] * n
            dh = [0.0] * (5 * n + 1)
            q_heads = [0.0] * n
            q_rods = [0.0] * n
            q_pump = 0.0
            for i in rng:
                j = 5 * i
                p1, p2, xv, xvd, s = h[j], h[j + 1], h[j + 2], h[j + 3], h[j + 4]
                x, xd = xs[i], vs[i]
                A1, A2, L = geo[i]
                V01, V02 = vols[i]
                Ci, b, Fc, vci = fric[i]
                # spool
                if spool[i][0]:
                    dh[j + 2] = xvd
                    dh[j + 3] = spool[i][1] * (usat[i] - xv) - spool[i][2] * xvd
                e = opening[i]
                # flows: q1 into head, q2 out of rod side
                if e > 0.0:
                    qi = q_in(i, ps) if saturated else qreg[i]
                    dpo = p2 - pt
                    q1 = qi
                    q2 = kout[i][1] * e * ssqrt(dpo, dlt)
                elif e < 0.0:
                    qi = q_in(i, ps) if saturated else qreg[i]
                    dpo = p1 - pt
                    q1 = kout[i][0] * e * ssqrt(dpo, dlt)
                    q2 = -qi
                else:
                    qi = q1 = q2 = 0.0
                q_pump += qi
                # compensator throttle target (p_s - p_load - Δp_c)+
                if tau_c > 0.0 and not down:
                    target = ps - pload[i] - dpc
                    target = weight[i] * target if target > 0.0 else 0.0
                    dh[j + 4] = (target - s) / tau_c
                # forces
                f = A1 * p1 - A2 * p2 - b * xd - Fc * tanh(xd * vci)
                if stops:
                    f += end_stop(x, xd, L, kes, ces)
                forces[i] = f
                dh[j], dh[j + 1] = chamber_rates(p1, p2, x, xd, q1, q2, A1, A2, L, V01, V02, Ci, beta, lim,
                                                 pmin, pmax, pcrack, krel)
                q_heads[i] = q1
                q_rods[i] = q2
            if tau_p > 0.0:
                dh[-1] = (p_set - pp) / tau_p
            if aux:
                return forces, dh, {"head_flow": q_heads, "rod_flow": q_rods, "supply_pressure": ps,
                                    "pump_flow": q_pump, "load_sensing_pressure": p_ls}
            return forces, dh

        return hyd

    def project(self, h: Sequence[float]) -> tuple:
        """Clamp chamber pressures into [cavitation_pressure, relief_pressure] (identity inside)."""
        pl = self.params.pressure_limits
        if not pl.enabled:
            return tuple(h)
        lo, hi = pl.cavitation_pressure, pl.relief_pressure
        out = list(h)
        for i in range(self.n):
            for j in (5 * i, 5 * i + 1):
                v = out[j]
                if v < lo:
                    out[j] = lo
                elif v > hi:
                    out[j] = hi
        return tuple(out)
