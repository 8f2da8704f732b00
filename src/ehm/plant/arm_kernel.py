"""Compiled (numba) integration kernel of the working-arm plant: the same arithmetic as the Python model.

:class:`ehm.plant.arm_plant.WorkingArmPlant` is written once in plain Python floats
(:meth:`ehm.plant.load_sensing.LoadSensingCircuit.build_rhs` for the hydraulics,
:meth:`ehm.plant.arm_dynamics.WorkingArmDynamics.forward_dynamics_fast` for the mechanics,
:func:`ehm.plant.integrators.rk4_steps` for the integration). That model stays the reference: the Radau
accuracy tests and the physics tests run on it. This module is a line-by-line transcription of those three
pieces into one numba function per control period, so that the 3-cylinder arm runs well above real time
(issue 4's target is ≥ 30×; the Python model runs at about 10× at 2 substeps). The transcription keeps
the order of every floating-point operation and calls the same libm functions, and numba compiles without
``fastmath`` (no re-association, no contraction into FMA), so the two backends give the same bits; the
tests in ``tests/unit/test_arm_kernel.py`` check that over whole excitations, end stops, relief, flow
saturation and lags included. The plain-float helpers both share (:func:`ehm.plant.valve.signed_sqrt`,
:mod:`ehm.plant.chamber`) are compiled as they are rather than copied.

Parameters are packed into three float arrays (globals ``G``, sections ``S`` one row per section,
mechanics ``D``) by :class:`ArmKernel`; the column indices are the module constants below.

numba is a pinned dependency (``requirements.txt``) imported on first use (:mod:`ehm.jit`); without it the
plant runs the Python model (backend "auto") or refuses to start (backend "numba").
"""

from __future__ import annotations

import math

import numpy as np

from ehm.jit import njit
from ehm.plant.chamber import chamber_pressure_rates as _chamber_pressure_rates
from ehm.plant.chamber import end_stop_force as _end_stop_force
from ehm.plant.load_sensing import _BISECTION_ITERATIONS, _BISECTION_TOLERANCE, STATES_PER_SECTION
from ehm.plant.valve import signed_sqrt as _ssqrt  # plain math: numba compiles it as it is

# ---- global parameter indices (G)
G_DPC, G_TAU_C, G_BAND, G_TAU_P, G_QMAX, G_BETA, G_PT, G_DLT = range(8)
G_LIM, G_PMIN, G_PMAX, G_PCRACK, G_KREL, G_STOPS, G_KES, G_CES = range(8, 16)
G_PMAX_PUMP, G_MARGIN, G_DOWN = 16, 17, 18
N_G = 19
# ---- per-section columns (S)
S_SPOOL_ON, S_W2, S_2ZW, S_OV, S_A1, S_A2, S_L, S_V01, S_V02 = range(9)
S_CI, S_B, S_FC, S_VCI, S_KIN_H, S_KIN_R, S_KOUT_H, S_KOUT_R, S_EXT = range(9, 18)
N_S = 18
# ---- mechanics (D): constant parts of D, lever products, CoM angles, gravity products, cylinder
# triangles (a, b, offset) and retracted lengths, joint damping
D_D11, D_D22, D_D33, D_K12A, D_K12B, D_K13, D_K23 = range(7)
D_DELTA = 7          # 3 entries: d1, d2, d3
D_G1A, D_G1B, D_G2A, D_G2B, D_G3 = range(10, 15)
D_TRI = 15           # 3 x (a, b, offset)
D_L0 = 24            # 3 entries
D_DAMP = 27          # 3 entries
N_D = 30
#: Scratch rows per section used inside the right-hand side.
_WK_ROWS = 10


def _q_in(i, ps, pload, kmi, y, off, tau_c, dpc, dlt, down, p_ls):
    """Meter-in flow of section i at supply pressure ps (the ``q_in`` closures of ``build_rhs``; down:
    downstream compensators, every edge at min(ps − p_ls, Δp_c, ps − p_load))."""
    if down:
        dp = ps - p_ls
        if dp > dpc:
            dp = dpc
        dq = ps - pload[i]
        if dq < dp:
            dp = dq
    elif tau_c == 0.0:
        dp = ps - pload[i]
        if dp > dpc:
            dp = dpc
    else:
        dp = ps - pload[i] - y[off + 5 * i + 4]
    if dp > 0.0:
        return kmi[i] * _ssqrt(dp, dlt)
    return 0.0


def _hyd(y, off, xs, vs, usat, G, S, wk, forces, dy):
    """LS circuit (``LoadSensingCircuit.build_rhs``): writes forces and dh/dt (into dy[off:]); returns
    (supply pressure, pump flow, LS pressure); head/rod flows are left in wk[6], wk[7]."""
    n = S.shape[0]
    opening, weight, pload, kmi, qreg = wk[0], wk[1], wk[2], wk[3], wk[4]
    q_heads, q_rods = wk[6], wk[7]
    pt = G[G_PT]
    band = G[G_BAND]
    pp = y[off + 5 * n]
    p_ls = pt
    for i in range(n):
        j = off + 5 * i
        xv = y[j + 2]
        if S[i, S_SPOOL_ON] != 0.0:
            xm = -1.0 if xv < -1.0 else (1.0 if xv > 1.0 else xv)
        else:
            xm = usat[i]
        o = S[i, S_OV]
        if o > 0.0:
            e = (xm - o) / (1.0 - o) if xm > o else ((xm + o) / (1.0 - o) if xm < -o else 0.0)
        else:
            e = xm
        opening[i] = e
        pload[i] = 0.0
        kmi[i] = 0.0
        if e > 0.0:
            pload[i] = y[j]
            kmi[i] = S[i, S_KIN_H] * e
        elif e < 0.0:
            pload[i] = y[j + 1]
            kmi[i] = -S[i, S_KIN_R] * e
        a = e if e > 0.0 else -e
        w = 1.0 if a >= band else a / band
        weight[i] = w
        pli = pt + w * (pload[i] - pt)
        if pli > p_ls:
            p_ls = pli
    p_set = p_ls + G[G_MARGIN]
    if p_set > G[G_PMAX_PUMP]:
        p_set = G[G_PMAX_PUMP]
    tau_p = G[G_TAU_P]
    tau_c = G[G_TAU_C]
    down = G[G_DOWN] != 0.0
    dpc = G[G_DPC]
    dlt = G[G_DLT]
    p_reg = p_set if tau_p == 0.0 else pp
    total = 0.0
    for i in range(n):
        qreg[i] = 0.0
        if kmi[i] != 0.0:
            qreg[i] = _q_in(i, p_reg, pload, kmi, y, off, tau_c, dpc, dlt, down, p_ls)
            total += qreg[i]
    ps = p_reg
    saturated = False
    qmax = G[G_QMAX]
    if total > qmax:
        lo, hi = pt, p_reg
        for _ in range(_BISECTION_ITERATIONS):
            mid = 0.5 * (lo + hi)
            tot = 0.0
            for i in range(n):
                if kmi[i] != 0.0:
                    tot += _q_in(i, mid, pload, kmi, y, off, tau_c, dpc, dlt, down, p_ls)
            if tot > qmax:
                hi = mid
            else:
                lo = mid
            if hi - lo <= _BISECTION_TOLERANCE:
                break
        ps = lo
        saturated = True
    beta = G[G_BETA]
    lim = G[G_LIM] != 0.0
    pmin, pmax, pcrack, krel = G[G_PMIN], G[G_PMAX], G[G_PCRACK], G[G_KREL]
    stops = G[G_STOPS] != 0.0
    kes, ces = G[G_KES], G[G_CES]
    q_pump = 0.0
    for i in range(n):
        j = off + 5 * i
        p1, p2, xv, xvd, s = y[j], y[j + 1], y[j + 2], y[j + 3], y[j + 4]
        x, xd = xs[i], vs[i]
        A1, A2, L = S[i, S_A1], S[i, S_A2], S[i, S_L]
        V01, V02 = S[i, S_V01], S[i, S_V02]
        Ci, b, Fc, vci = S[i, S_CI], S[i, S_B], S[i, S_FC], S[i, S_VCI]
        dy[j + 2] = 0.0
        dy[j + 3] = 0.0
        dy[j + 4] = 0.0
        if S[i, S_SPOOL_ON] != 0.0:
            dy[j + 2] = xvd
            dy[j + 3] = S[i, S_W2] * (usat[i] - xv) - S[i, S_2ZW] * xvd
        e = opening[i]
        if e > 0.0:
            qi = _q_in(i, ps, pload, kmi, y, off, tau_c, dpc, dlt, down, p_ls) if saturated else qreg[i]
            dpo = p2 - pt
            q1 = qi
            q2 = S[i, S_KOUT_R] * e * _ssqrt(dpo, dlt)
        elif e < 0.0:
            qi = _q_in(i, ps, pload, kmi, y, off, tau_c, dpc, dlt, down, p_ls) if saturated else qreg[i]
            dpo = p1 - pt
            q1 = S[i, S_KOUT_H] * e * _ssqrt(dpo, dlt)
            q2 = -qi
        else:
            qi = 0.0
            q1 = 0.0
            q2 = 0.0
        q_pump += qi
        if tau_c > 0.0 and not down:
            target = ps - pload[i] - dpc
            target = weight[i] * target if target > 0.0 else 0.0
            dy[j + 4] = (target - s) / tau_c
        f = A1 * p1 - A2 * p2 - b * xd - Fc * math.tanh(xd * vci)
        if stops:
            f += _end_stop_force(x, xd, L, kes, ces)
        forces[i] = f
        dy[j], dy[j + 1] = _chamber_pressure_rates(p1, p2, x, xd, q1, q2, A1, A2, L, V01, V02, Ci, beta, lim,
                                                   pmin, pmax, pcrack, krel)
        q_heads[i] = q1
        q_rods[i] = q2
    dy[off + 5 * n] = (p_set - pp) / tau_p if tau_p > 0.0 else 0.0
    return ps, q_pump, p_ls


def _xpos(D, i, q):
    """``ArmKinematics.cylinder_position``."""
    a, b, o = D[D_TRI + 3 * i], D[D_TRI + 3 * i + 1], D[D_TRI + 3 * i + 2]
    return math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(q + o)) - D[D_L0 + i]


def _ratio(D, i, q):
    """``ArmKinematics.transmission`` (dx_i/dq_i)."""
    a, b, o = D[D_TRI + 3 * i], D[D_TRI + 3 * i + 1], D[D_TRI + 3 * i + 2]
    phi = q + o
    return a * b * math.sin(phi) / math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(phi))


def _cylinders_and_circuit(y, usat, G, S, D, wk, dy):
    """Cylinder positions/velocities from the joints (into wk[5], wk[8]), then the circuit: forces into
    wk[9] (without external forces), dh/dt into dy; returns (ps, q_pump, p_ls)."""
    n = S.shape[0]
    xs, vs, forces = wk[5], wk[8], wk[9]
    for i in range(n):
        xs[i] = _xpos(D, i, y[i])
        vs[i] = _ratio(D, i, y[i]) * y[n + i]
    return _hyd(y, 2 * n, xs, vs, usat, G, S, wk, forces, dy)


def _rhs(y, ext, usat, G, S, D, wk, dy):
    """Full right-hand side (``WorkingArmPlant._build_rhs``) into dy; returns (ps, q_pump, p_ls)."""
    n = 3
    forces = wk[9]
    ps, q_pump, p_ls = _cylinders_and_circuit(y, usat, G, S, D, wk, dy)
    for i in range(n):
        if S[i, S_EXT] != 0.0:
            forces[i] += ext[i]
    # forward dynamics (WorkingArmDynamics.forward_dynamics_fast with _M, _h, _G inlined)
    q1, q2, q3 = y[0], y[1], y[2]
    w1, w2, w3 = y[3], y[4], y[5]
    d1, d2, d3 = D[D_DELTA], D[D_DELTA + 1], D[D_DELTA + 2]
    t1 = q1
    t2 = q1 + q2
    t3 = t2 + q3
    D12 = D[D_K12A] * math.cos(t1 - t2 - d2) + D[D_K12B] * math.cos(t1 - t2)
    D13 = D[D_K13] * math.cos(t1 - t3 - d3)
    D23 = D[D_K23] * math.cos(t2 - t3 - d3)
    D11, D22, D33 = D[D_D11], D[D_D22], D[D_D33]
    M33 = D33
    M23 = D23 + D33
    M22 = D22 + 2.0 * D23 + D33
    M13 = D13 + D23 + D33
    M12 = D12 + D13 + M22
    M11 = D11 + 2.0 * (D12 + D13) + M22
    o1 = w1
    o2 = w1 + w2
    o3 = o2 + w3
    S12 = D[D_K12A] * math.sin(q1 - t2 - d2) + D[D_K12B] * math.sin(q1 - t2)
    S13 = D[D_K13] * math.sin(q1 - t3 - d3)
    S23 = D[D_K23] * math.sin(t2 - t3 - d3)
    a1, a2, a3 = o1 * o1, o2 * o2, o3 * o3
    h1 = S12 * a2 + S13 * a3
    h2 = -S12 * a1 + S23 * a3
    h3 = -S13 * a1 - S23 * a2
    c1, c2, c3 = h1 + h2 + h3, h2 + h3, h3
    G1 = D[D_G1A] * math.cos(q1 + d1) + D[D_G1B] * math.cos(q1)
    G2 = D[D_G2A] * math.cos(t2 + d2) + D[D_G2B] * math.cos(t2)
    G3 = D[D_G3] * math.cos(t3 + d3)
    g1, g2, g3 = G1 + G2 + G3, G2 + G3, G3
    b1 = _ratio(D, 0, q1) * forces[0] - c1 - g1 - D[D_DAMP] * w1
    b2 = _ratio(D, 1, q2) * forces[1] - c2 - g2 - D[D_DAMP + 1] * w2
    b3 = _ratio(D, 2, q3) * forces[2] - c3 - g3 - D[D_DAMP + 2] * w3
    A11 = M22 * M33 - M23 * M23
    A12 = M13 * M23 - M12 * M33
    A13 = M12 * M23 - M13 * M22
    A22 = M11 * M33 - M13 * M13
    A23 = M12 * M13 - M11 * M23
    A33 = M11 * M22 - M12 * M12
    det = M11 * A11 + M12 * A12 + M13 * A13
    dy[0], dy[1], dy[2] = w1, w2, w3
    dy[3] = (A11 * b1 + A12 * b2 + A13 * b3) / det
    dy[4] = (A12 * b1 + A22 * b2 + A23 * b3) / det
    dy[5] = (A13 * b1 + A23 * b2 + A33 * b3) / det
    return ps, q_pump, p_ls


def _advance(y, h, nsub, ext, usat, G, S, D, wk, k1, k2, k3, k4, tmp):
    """``rk4_steps`` with the plant's projection: nsub RK4 steps of h [s] from y (in place).

    ext: (nsub, 3, n) external forces at the stage times t, t + h/2, t + h of each substep."""
    m = y.shape[0]
    n = S.shape[0]
    h2 = 0.5 * h
    h6 = h / 6.0
    off = 2 * n
    for k in range(nsub):
        _rhs(y, ext[k, 0], usat, G, S, D, wk, k1)
        for i in range(m):
            tmp[i] = y[i] + h2 * k1[i]
        _rhs(tmp, ext[k, 1], usat, G, S, D, wk, k2)
        for i in range(m):
            tmp[i] = y[i] + h2 * k2[i]
        _rhs(tmp, ext[k, 1], usat, G, S, D, wk, k3)
        for i in range(m):
            tmp[i] = y[i] + h * k3[i]
        _rhs(tmp, ext[k, 2], usat, G, S, D, wk, k4)
        for i in range(m):
            y[i] = y[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        if G[G_LIM] != 0.0:
            lo, hi = G[G_PMIN], G[G_PMAX]
            for i in range(n):
                for j in (off + 5 * i, off + 5 * i + 1):
                    if y[j] < lo:
                        y[j] = lo
                    elif y[j] > hi:
                        y[j] = hi


def _operating_point(y, ext, usat, G, S, D, wk, dy, out):
    """Forces (without the external ones), head/rod flows and (ps, q_pump, p_ls) at state y into out:
    out[0:n] forces, out[n:2n] head flows, out[2n:3n] rod flows, out[3n:3n+3] (ps, q_pump, p_ls)."""
    n = S.shape[0]
    forces = wk[9]
    ps, q_pump, p_ls = _cylinders_and_circuit(y, usat, G, S, D, wk, dy)
    for i in range(n):
        out[i] = forces[i]
        out[n + i] = wk[6, i]
        out[2 * n + i] = wk[7, i]
    out[3 * n] = ps
    out[3 * n + 1] = q_pump
    out[3 * n + 2] = p_ls


_compiled = False


def _compile() -> None:
    """Replace the module's kernel functions by their numba dispatchers (once). Compilation itself happens
    at the first call (or is loaded from numba's on-disk cache next to this file)."""
    global _compiled, _ssqrt, _end_stop_force, _chamber_pressure_rates, _q_in, _hyd, _xpos, _ratio
    global _cylinders_and_circuit, _rhs, _advance, _operating_point
    if _compiled:
        return
    (_ssqrt, _end_stop_force, _chamber_pressure_rates, _q_in, _hyd, _xpos, _ratio, _cylinders_and_circuit, _rhs,
     _advance, _operating_point) = njit(
        _ssqrt, _end_stop_force, _chamber_pressure_rates, _q_in, _hyd, _xpos, _ratio, _cylinders_and_circuit,
        _rhs, _advance, _operating_point)
    _compiled = True


class ArmKernel:
    """Compiled stepping of one :class:`~ehm.plant.arm_plant.WorkingArmPlant` (3 cylinders).

    Parameters
    ----------
    circuit : LoadSensingCircuit
    dynamics : WorkingArmDynamics
    ext_mask : sequence of bool
        Which cylinders have an external force profile.

    Raises
    ------
    RuntimeError
        numba is not importable.
    ValueError
        Not a 3-section circuit on a WorkingArmDynamics.
    """

    def __init__(self, circuit, dynamics, ext_mask):
        _compile()
        from ehm.plant.arm_dynamics import WorkingArmDynamics
        if not isinstance(dynamics, WorkingArmDynamics) or circuit.n != 3:
            raise ValueError("the compiled arm backend needs a WorkingArmDynamics with 3 cylinders")
        p = circuit.params
        pump, comp, pl, es = p.pump, p.compensator, p.pressure_limits, p.end_stops
        G = np.zeros(N_G)
        G[G_DPC], G[G_TAU_C], G[G_BAND] = comp.pressure_drop, comp.lag, comp.signal_band
        G[G_TAU_P], G[G_QMAX], G[G_BETA] = pump.lag, pump.max_flow, p.bulk_modulus
        G[G_PT], G[G_DLT] = p.tank_pressure, p.sqrt_regularisation
        G[G_LIM], G[G_PMIN], G[G_PMAX] = float(pl.enabled), pl.cavitation_pressure, pl.relief_pressure
        G[G_PCRACK], G[G_KREL] = pl.relief_pressure - pl.relief_override, pl.relief_gain
        G[G_STOPS], G[G_KES], G[G_CES] = float(es.enabled), es.stiffness, es.damping
        G[G_PMAX_PUMP], G[G_MARGIN] = pump.max_pressure, pump.margin
        G[G_DOWN] = float(comp.kind == "downstream")
        S = np.zeros((circuit.n, N_S))
        for i, (s, c) in enumerate(zip(p.sections, circuit.cylinders)):
            sp = s.spool
            S[i, S_SPOOL_ON], S[i, S_W2], S[i, S_2ZW] = float(sp.enabled), sp.natural_frequency ** 2, \
                2 * sp.damping * sp.natural_frequency
            S[i, S_OV], S[i, S_A1], S[i, S_A2], S[i, S_L] = s.overlap, c.head_area, c.rod_area, c.stroke
            S[i, S_V01], S[i, S_V02] = s.dead_volume_head, s.dead_volume_rod
            S[i, S_CI], S[i, S_B], S[i, S_FC] = s.leakage, s.viscous_friction, s.coulomb_friction
            S[i, S_VCI] = 1.0 / s.coulomb_velocity
            S[i, S_KIN_H], S[i, S_KIN_R] = circuit._kin[i]
            S[i, S_KOUT_H], S[i, S_KOUT_R] = circuit._kout[i]
            S[i, S_EXT] = float(bool(ext_mask[i]))
        dyn = dynamics
        D = np.zeros(N_D)
        D[D_D11], D[D_D22], D[D_D33] = dyn._D11, dyn._D22, dyn._D33
        D[D_K12A], D[D_K12B], D[D_K13], D[D_K23] = dyn._k12a, dyn._k12b, dyn._k13, dyn._k23
        D[D_DELTA:D_DELTA + 3] = dyn._d
        D[D_G1A], D[D_G1B], D[D_G2A], D[D_G2B], D[D_G3] = dyn._g1a, dyn._g1b, dyn._g2a, dyn._g2b, dyn._g3
        for i in range(3):
            a, b, off, _ = dyn._tri[i]
            D[D_TRI + 3 * i:D_TRI + 3 * i + 3] = (a, b, off)
            D[D_L0 + i] = dyn._l0[i]
        self.G, self.S, self.D = G, S, D
        self.n = circuit.n
        m = 2 * self.n + STATES_PER_SECTION * self.n + 1
        self.n_states = m
        self._wk = np.zeros((_WK_ROWS, self.n))
        self._k = [np.zeros(m) for _ in range(5)]
        self._dy = np.zeros(m)
        self._y = np.zeros(m)
        self._usat = np.zeros(self.n)
        self._out = np.zeros(3 * self.n + 3)
        self._ext = {}

    def ext_buffer(self, nsub: int) -> np.ndarray:
        """Zeroed buffer (nsub, 3, n) for the external forces at the stage times (reused per nsub)."""
        buf = self._ext.get(nsub)
        if buf is None:
            buf = self._ext[nsub] = np.zeros((nsub, 3, self.n))
        return buf

    def advance(self, y, h: float, nsub: int, usat, ext) -> tuple:
        """State tuple after ``nsub`` RK4 steps of ``h`` [s] from the state tuple ``y`` with saturated
        spool commands ``usat`` (n,) and external forces ``ext`` (from :meth:`ext_buffer`)."""
        ya = self._y
        ya[:] = y
        self._usat[:] = usat
        k1, k2, k3, k4, tmp = self._k
        _advance(ya, h, nsub, ext, self._usat, self.G, self.S, self.D, self._wk, k1, k2, k3, k4, tmp)
        return tuple(ya.tolist())

    def operating_point(self, y, usat) -> tuple:
        """(forces (n,) [N] without external forces, head flows, rod flows (n,) [m³/s], supply pressure
        [Pa], pump flow [m³/s], LS pressure [Pa]) at state tuple y."""
        ya = self._y
        ya[:] = y
        self._usat[:] = usat
        out = self._out
        _operating_point(ya, self._ext_zero(), self._usat, self.G, self.S, self.D, self._wk, self._dy, out)
        n = self.n
        o = out.tolist()
        return o[:n], o[n:2 * n], o[2 * n:3 * n], o[3 * n], o[3 * n + 1], o[3 * n + 2]

    def _ext_zero(self):
        return self.ext_buffer(1)[0, 0]
