r"""The per-axis law of the third-order (jerk-limited) nonlinear-filter planner, in plain floats.

Written once so that numba can compile it unchanged (:func:`compiled_jerk_step`, no ``fastmath``: the same
IEEE operations, so the same bits as the Python run of the same functions).

State and step (jerk held over a period T)
------------------------------------------
``a⁺ = a + T j``, ``v⁺ = v + T a + T²/2 j``, ``x⁺ = x + T v + T²/2 a + T³/6 j``.
The reference (x_d, ẋ_d, ẍ_d) is taken to move with constant ẍ_d over the step (the second-order hold of
the planning layer), so the error e = x − x_d, ė, ë obeys the same chain with input j.

The law: largest progress that can still stop on the reference
---------------------------------------------------------------
``stop_position(e, ė, ë)`` is where the error ends if the planner brakes now, time-optimally in
continuous time: the error velocity and acceleration go to (0, 0) with the jerk at its bound, through an
acceleration peak a₁ that is clipped at the error-acceleration bound (then held), eqs. in the code. It is
increasing in the jerk of the step, g(j) = stop_position(state after j). Each step:

1. the jerk box [j_lo, j_hi]: jerk bounds, the next acceleration inside [a_min, a_max], and the next
   velocity such that it can still be stopped at the jerk bound inside [v_min, v_max]
   (``v⁺ + a⁺²/(2 j_b) ≤ v_max`` for a⁺ ≥ 0, mirrored below, with the braking jerk
   j_b = min(|j_min|, 4|a_min|/T): the step on which braking brings the acceleration through 0 may end
   clipped at a_min, and this j_b keeps that step's velocity sample inside the bound; with it the set is
   invariant under braking on the sampling grid);
2. a three-step dead-beat landing: if the jerks j₀, j₁, j₂ that put the error exactly at (0, 0, 0) in
   three steps lie in the jerk bounds and keep every sample inside the velocity and acceleration bounds,
   j = j₀ (arrival exactly on the reference);
3. otherwise j = j_hi if g(j_hi) ≤ 0, j = j_lo if g(j_lo) ≥ 0, else the root of g in the box
   (bisection, :data:`BISECTION_STEPS`): the next state lies on the braking curve.

If the box is empty (a bound shrank under the current state) the acceleration bound wins over the
velocity bound and the jerk bound over both (the planner brakes as hard as the jerk bound allows).
"""

from __future__ import annotations

import math

from ehm.jit import import_numba

#: Most evaluations of the root search for g (the admissible side is kept, so the resolution costs
#: progress, never safety: 2^-28 of 2·j_max moves x by < 1e-14 m per step).
BISECTION_STEPS = 40
#: The root search stops when the jerk interval is this fraction of the box (or g is met to rounding).
JERK_RESOLUTION = 2.0 ** -28
#: A dead-beat landing may cross the reference by at most this fraction of the error it starts from
#: (rounding of the three-step solve; larger crossings are overshoot and the landing is not taken).
DEADBEAT_CROSSING_TOLERANCE = 1e-9
#: Crossings of the reference below this distance [m] are rounding, not overshoot.
ROUNDING_DISTANCE = 1e-15
#: The braking curve is aimed this many (j_max − j_min)·T³ short of the reference; the dead-beat
#: landing covers that last bit without crossing it.
APPROACH_MARGIN = 0.05
#: Floor of the braking authority (as a fraction of a_max − a_min) when ẍ_d lies outside the bounds.
BRAKE_FLOOR_FRACTION = 1e-6
#: Rows of the work array (15, n).
(R_POS, R_VEL, R_ACC, R_VMIN, R_VMAX, R_AMIN, R_AMAX, R_JMIN, R_JMAX,
 R_OUT_POS, R_OUT_VEL, R_OUT_ACC, R_OUT_JERK, R_OUT_MEAN_ACC, R_SPARE) = range(15)
WORK_ROWS = 15


def _seg_x(e, v, a, j, t):
    return e + t * v + 0.5 * t * t * a + t * t * t * j / 6.0


def _seg_v(v, a, j, t):
    return v + t * a + 0.5 * t * t * j


def _seg_extreme(e, v, a, j, t, sign):
    """Largest sign·(error) [m] over a constant-jerk segment of duration t (ends and velocity zeros)."""
    best = sign * e
    end = sign * _seg_x(e, v, a, j, t)
    if end > best:
        best = end
    if j == 0.0:
        if a != 0.0:
            tr = -v / a
            if 0.0 < tr < t:
                x = sign * (e + tr * v + 0.5 * tr * tr * a)
                if x > best:
                    best = x
        return best
    disc = a * a - 2.0 * j * v
    if disc >= 0.0:
        r = math.sqrt(disc)
        for tr in ((-a + r) / j, (-a - r) / j):
            if 0.0 < tr < t:
                x = sign * _seg_x(e, v, a, j, tr)
                if x > best:
                    best = x
    return best


def _braking(v, a, vr, alo, ahi, jlo, jhi):
    """The braking profile of a state with residual velocity ``vr`` ≠ 0 (the velocity left once the
    acceleration is brought to 0 at the jerk bound): jerk j1 for t1 to the acceleration peak a1 (clipped
    at its bound), a1 held for t2, then jerk j3 to a = 0. Returns (a1, j1, t1, t2, j3)."""
    if vr > 0.0:
        c = 1.0 / (2.0 * -jlo) + 1.0 / (2.0 * jhi)
        a1 = -math.sqrt((v + a * a / (2.0 * -jlo)) / c)
        if a1 < alo:
            a1 = alo
        j1 = jlo if a1 <= a else jhi
        j3 = jhi
    else:
        c = 1.0 / (2.0 * jhi) + 1.0 / (2.0 * -jlo)
        a1 = math.sqrt((-v + a * a / (2.0 * jhi)) / c)
        if a1 > ahi:
            a1 = ahi
        j1 = jhi if a1 >= a else jlo
        j3 = jlo
    t1 = (a1 - a) / j1
    dv1 = (a1 * a1 - a * a) / (2.0 * j1)
    dv3 = -a1 * a1 / (2.0 * j3)
    t2 = -(v + dv1 + dv3) / a1
    if t2 < 0.0:
        t2 = 0.0
    return a1, j1, t1, t2, j3


def stop_extreme(e, v, a, alo, ahi, jlo, jhi, sign):
    """The time-optimal stop of (ė, ë) = (v, a) → (0, 0) from error e [m], with error-acceleration bounds
    alo < 0 < ahi [m/s²] and jerk bounds jlo < 0 < jhi [m/s³]: the largest sign·e along it times sign
    (sign = +1: the highest error reached, −1: the lowest), ends included.

    The profile: the acceleration goes at the jerk bound to a peak a₁ (clipped at alo / ahi, then held),
    then back to 0 at the opposite jerk bound, a₁ chosen so that the velocity ends at 0 together with
    the acceleration: with v_r = v + a|a|/(2|j|) (the velocity left after bringing a to 0 directly),
    v_r > 0 needs a₁ = −√((v + a²/(2|j_lo|)) / (1/(2|j_lo|) + 1/(2 j_hi))) < 0, v_r < 0 the mirror."""
    if a > 0.0:
        vr = v + a * a / (2.0 * -jlo)
    else:
        vr = v - a * a / (2.0 * jhi)
    if vr == 0.0:
        if a == 0.0:
            return e
        j = jlo if a > 0.0 else jhi
        return sign * _seg_extreme(e, v, a, j, -a / j, sign)
    a1, j1, t1, t2, j3 = _braking(v, a, vr, alo, ahi, jlo, jhi)
    t3 = -a1 / j3
    best = _seg_extreme(e, v, a, j1, t1, sign)
    e1 = _seg_x(e, v, a, j1, t1)
    v1 = _seg_v(v, a, j1, t1)
    x = _seg_extreme(e1, v1, a1, 0.0, t2, sign)
    if x > best:
        best = x
    e2 = e1 + t2 * v1 + 0.5 * t2 * t2 * a1
    v2 = v1 + t2 * a1
    x = _seg_extreme(e2, v2, a1, j3, t3, sign)
    if x > best:
        best = x
    return sign * best


def stop_position(e, v, a, alo, ahi, jlo, jhi):
    """Error [m] at the end of the stop of :func:`stop_extreme` (where the braking curve ends)."""
    if a > 0.0:
        vr = v + a * a / (2.0 * -jlo)
    else:
        vr = v - a * a / (2.0 * jhi)
    if vr == 0.0:
        if a == 0.0:
            return e
        j = jlo if a > 0.0 else jhi
        return _seg_x(e, v, a, j, -a / j)
    a1, j1, t1, t2, j3 = _braking(v, a, vr, alo, ahi, jlo, jhi)
    e1 = _seg_x(e, v, a, j1, t1)
    v1 = _seg_v(v, a, j1, t1)
    e2 = e1 + t2 * v1 + 0.5 * t2 * t2 * a1
    v2 = v1 + t2 * a1
    return _seg_x(e2, v2, a1, j3, -a1 / j3)


def _next_stop(e, v, a, j, T, alo, ahi, jlo, jhi, sign):
    """stop_extreme of the state after one step with jerk j."""
    en = e + T * v + 0.5 * T * T * a + T * T * T * j / 6.0
    vn = v + T * a + 0.5 * T * T * j
    an = a + T * j
    # + the distance the velocity towards the reference covers in one period: the discrete steps can
    # start a braking phase up to one period later than the continuous profile assumes (sign·g stays
    # increasing in sign·j, which the bisection needs)
    lead = sign * vn
    if lead < 0.0:
        lead = 0.0
    return stop_extreme(en, vn, an, alo, ahi, jlo, jhi, sign) + sign * lead * T


def jerk_box(T, v, a, vmin, vmax, amin, amax, jmin, jmax):
    """(j_lo, j_hi) [m/s³] of step 1 of the law for absolute velocity v [m/s] and acceleration a [m/s²]."""
    # next acceleration u = a + T j: bounds on u from the velocity invariant set. The braking jerk of the
    # set is capped at 4·|a_bound|/T: the step on which the acceleration crosses 0 ends clipped at the
    # opposite acceleration bound (a_min below, a_max above), and the velocity sample after it stays
    # inside the bound for every acceleration before it only if jb·T/4 ≤ |a_bound| (the sample's margin is
    # T/2·(|a_bound| − jb·T/4) in the worst case, a = −jb·T/2)
    jb = -jmin
    if amin < 0.0 and jb > -4.0 * amin / T:
        jb = -4.0 * amin / T
    jp = jmax
    if amax > 0.0 and jp > 4.0 * amax / T:
        jp = 4.0 * amax / T
    s = v + 0.5 * T * a - vmax
    if s <= 0.0:
        u_hi = jb * (-0.5 * T + math.sqrt(0.25 * T * T - 2.0 * s / jb))
    else:
        u_hi = 2.0 * (vmax - v) / T - a
    s = vmin - v - 0.5 * T * a
    if s <= 0.0:
        u_lo = jp * (0.5 * T - math.sqrt(0.25 * T * T - 2.0 * s / jp))
    else:
        u_lo = 2.0 * (vmin - v) / T - a
    # the acceleration bounds have priority over the velocity bounds
    if u_hi > amax:
        u_hi = amax
    if u_lo < amin:
        u_lo = amin
    if u_hi < amin:
        u_hi = amin
    if u_lo > amax:
        u_lo = amax
    if u_lo > u_hi:           # both velocity sides cannot hold: keep the acceleration-bound side
        u_lo = u_hi = 0.5 * (u_lo + u_hi)
    jl = (u_lo - a) / T
    jh = (u_hi - a) / T
    # the jerk bounds have priority over everything
    if jl < jmin:
        jl = jmin
    elif jl > jmax:
        jl = jmax
    if jh > jmax:
        jh = jmax
    elif jh < jmin:
        jh = jmin
    if jl > jh:
        jl = jh
    return jl, jh


def deadbeat(T, e, v, a):
    """Jerks (j0, j1, j2) [m/s³] that bring the error (e, v, a) exactly to (0, 0, 0) in three steps."""
    # solve A³s + A²B j0 + AB j1 + B j2 = 0 (closed form of the 3x3 inverse for this chain)
    # final acceleration:  a + T(j0 + j1 + j2) = 0
    # final velocity:      v + 3Ta + T²(5/2 j0 + 3/2 j1 + 1/2 j2) = 0
    # final position:      e + 3Tv + 9/2 T²a + T³(19/6 j0 + 7/6 j1 + 1/6 j2) = 0
    ra = -a / T
    rv = -(v + 3.0 * T * a) / (T * T)
    re = -(e + 3.0 * T * v + 4.5 * T * T * a) / (T * T * T)
    # j0 + j1 + j2 = ra;  5 j0 + 3 j1 + j2 = 2 rv;  19 j0 + 7 j1 + j2 = 6 re
    # subtract: 4 j0 + 2 j1 = 2 rv − ra;  18 j0 + 6 j1 = 6 re − ra  ->  6 j0 = 6 re − ra − 3(2 rv − ra)
    j0 = (6.0 * re - ra - 3.0 * (2.0 * rv - ra)) / 6.0
    j1 = (2.0 * rv - ra - 4.0 * j0) / 2.0
    j2 = ra - j0 - j1
    return j0, j1, j2


def axis_jerk(T, x, v, a, xd, vd, ad, vmin, vmax, amin, amax, jmin, jmax):
    """Jerk [m/s³] of the step for one axis (steps 1–3 of the module docstring)."""
    jl, jh = jerk_box(T, v, a, vmin, vmax, amin, amax, jmin, jmax)
    e = x - xd
    ev = v - vd
    ea = a - ad
    j0, j1, j2 = deadbeat(T, e, ev, ea)
    if j0 >= jl and j0 <= jh:
        ok = True
        for jj in (j0, j1, j2):
            if jj < jmin or jj > jmax:
                ok = False
        if ok:
            xs, vs, as_ = x, v, a
            for jj in (j0, j1, j2):
                xs, vs, as_ = (xs + T * vs + 0.5 * T * T * as_ + T * T * T * jj / 6.0,
                               vs + T * as_ + 0.5 * T * T * jj, as_ + T * jj)
                if vs < vmin or vs > vmax or as_ < amin or as_ > amax:
                    ok = False
                if (xs - xd) * e < 0.0 and abs(xs - xd) > DEADBEAT_CROSSING_TOLERANCE * abs(e) + ROUNDING_DISTANCE:
                    ok = False      # the landing must not pass the reference (no overshoot)
            if ok:
                return j0
    floor_ = BRAKE_FLOOR_FRACTION * (amax - amin)
    alo = amin - ad
    ahi = amax - ad
    if alo > -floor_:
        alo = -floor_
    if ahi < floor_:
        ahi = floor_
    # the side the error must still travel to (where braking now would end), and the braking curve aimed
    # a little short of the reference there (the dead-beat landing covers the rest); the extreme of the
    # error along the stop, not only its end, must stay short (a stop may pass the reference and return)
    s0 = stop_position(e, ev, ea, alo, ahi, jmin, jmax)
    short = APPROACH_MARGIN * (jmax - jmin) * T * T * T
    if s0 < -0.5 * short:
        sign = 1.0
    elif s0 > 0.5 * short:
        sign = -1.0
    else:
        sign = 0.0
    if sign == 0.0:
        # inside the landing band and the dead-beat landing not admissible (a bound): its first jerk,
        # clipped into the box
        if j0 < jl:
            return jl
        if j0 > jh:
            return jh
        return j0
    aim = -short
    # g(j) = sign·(extreme of the stop after j): increasing in sign·j
    if sign > 0.0:
        far, near = jh, jl
    else:
        far, near = jl, jh
    g_bad = _next_stop(e, ev, ea, far, T, alo, ahi, jmin, jmax, sign) * sign - aim
    if g_bad <= 0.0:
        return far
    g_ok = _next_stop(e, ev, ea, near, T, alo, ahi, jmin, jmax, sign) * sign - aim
    if g_ok >= 0.0:
        return near
    # root of g between near (g < 0, admissible) and far (g > 0): false position with the Illinois
    # halving, a bisection step whenever the interval did not shrink enough; the admissible end is kept
    ok, bad = near, far
    width = abs(far - near)
    tol = JERK_RESOLUTION * width
    side = 0
    for _ in range(BISECTION_STEPS):
        if abs(bad - ok) <= tol or -g_ok <= ROUNDING_DISTANCE:
            break
        mid = ok + (bad - ok) * (-g_ok) / (g_bad - g_ok)
        if not (min(ok, bad) < mid < max(ok, bad)):
            mid = 0.5 * (ok + bad)
        g = _next_stop(e, ev, ea, mid, T, alo, ahi, jmin, jmax, sign) * sign - aim
        if g <= 0.0:
            ok, g_ok = mid, g
            if side == -1:
                g_bad *= 0.5
            side = -1
        else:
            bad, g_bad = mid, g
            if side == 1:
                g_ok *= 0.5
            side = 1
    return ok


def jerk_step(work, xd, vd, ad, T):
    """One period for every axis of the (15, n) work array (rows R_*); reference tuples of n floats.
    Returns False (nothing changed) if a reference entry is not finite."""
    n = work.shape[1]
    for i in range(n):
        s = xd[i] + vd[i] + ad[i]
        if not (s - s == 0.0):
            return False
    for i in range(n):
        x = work[R_POS, i]
        v = work[R_VEL, i]
        a = work[R_ACC, i]
        j = axis_jerk(T, x, v, a, xd[i], vd[i], ad[i], work[R_VMIN, i], work[R_VMAX, i], work[R_AMIN, i],
                      work[R_AMAX, i], work[R_JMIN, i], work[R_JMAX, i])
        work[R_OUT_POS, i] = x + T * v + 0.5 * T * T * a + T * T * T * j / 6.0
        work[R_OUT_VEL, i] = v + T * a + 0.5 * T * T * j
        work[R_OUT_ACC, i] = a + T * j
        work[R_OUT_JERK, i] = j
        work[R_OUT_MEAN_ACC, i] = a + 0.5 * T * j
    for i in range(n):
        work[R_POS, i] = work[R_OUT_POS, i]
        work[R_VEL, i] = work[R_OUT_VEL, i]
        work[R_ACC, i] = work[R_OUT_ACC, i]
    return True


_compiled = {}
#: helpers of jerk_step, compiled in call order
_HELPERS = ("_seg_x", "_seg_v", "_seg_extreme", "_braking", "stop_extreme", "stop_position", "_next_stop", "jerk_box", "deadbeat", "axis_jerk")


def compiled_jerk_step(n: int):
    """numba dispatcher of :func:`jerk_step` for n axes, signature fixed to
    ``(float64[:, ::1], UniTuple(float64, n) ×3, float64)`` (other argument types raise TypeError at the
    call). The functions are compiled from a private copy of this module's namespace, so the Python
    functions here stay the pure-Python reference. RuntimeError without numba."""
    fn = _compiled.get(n)
    if fn is None:
        numba = import_numba()
        t = numba.types
        # no on-disk cache: the functions live in a private namespace (about 1 s to compile per process)
        opts = dict(cache=False, fastmath=False, error_model="python")
        ns = {"__name__": __name__, "math": math, "BISECTION_STEPS": BISECTION_STEPS, "BRAKE_FLOOR_FRACTION": BRAKE_FLOOR_FRACTION,
              "DEADBEAT_CROSSING_TOLERANCE": DEADBEAT_CROSSING_TOLERANCE,
              "APPROACH_MARGIN": APPROACH_MARGIN, "ROUNDING_DISTANCE": ROUNDING_DISTANCE,
              "JERK_RESOLUTION": JERK_RESOLUTION}
        ns.update({k: v for k, v in globals().items() if k.startswith("R_")})
        for k in _HELPERS + ("jerk_step",):
            f = globals()[k]
            ns[k] = type(f)(f.__code__, ns, f.__name__, f.__defaults__, f.__closure__)
        for k in _HELPERS:
            ns[k] = numba.njit(**opts)(ns[k])
        ref = t.UniTuple(t.float64, n)
        fn = _compiled[n] = numba.njit(t.boolean(t.float64[:, ::1], ref, ref, ref, t.float64), **opts)(ns["jerk_step"])
    return fn
