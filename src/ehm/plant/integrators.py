"""Fixed-step explicit integration in plain Python floats (deterministic: same inputs -> same bits).

The plants write their right-hand side once as ``rhs(t, state_tuple) -> derivative_tuple`` (plain
floats); :func:`rk4_steps` advances it by fixed steps and the accuracy tests feed the very same
function to scipy's Radau through :func:`as_ivp_fun`. ``project`` (optional) maps the state back into
its admissible set after every step (pressure bounds); it must be the identity inside that set.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

State = tuple
Rhs = Callable[[float, State], State]


def rk4_steps(rhs: Rhs, t: float, y: State, h: float, n: int,
              project: Optional[Callable[[State], State]] = None) -> tuple[float, State]:
    """Advance ``y`` from ``t`` by ``n`` classical Runge-Kutta-4 steps of size ``h`` [s].

    Parameters
    ----------
    rhs : callable
        ``rhs(t, y) -> dy/dt`` on tuples of floats.
    t : float
        Start time [s].
    y : tuple of float
        State at ``t``.
    h : float
        Step size [s] (> 0).
    n : int
        Number of steps (≥ 1).
    project : callable, optional
        Applied to the state after each step (e.g. clamping pressures into their bounds).

    Returns
    -------
    (t_end, y_end)
        Time ``t + n·h`` (accumulated as ``t0 + k·h`` to avoid drift) and the state there.
    """
    t0 = t
    h2 = 0.5 * h
    h6 = h / 6.0
    for k in range(n):
        t = t0 + k * h
        k1 = rhs(t, y)
        k2 = rhs(t + h2, tuple([a + h2 * b for a, b in zip(y, k1)]))
        k3 = rhs(t + h2, tuple([a + h2 * b for a, b in zip(y, k2)]))
        k4 = rhs(t + h, tuple([a + h * b for a, b in zip(y, k3)]))
        y = tuple([a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)])
        if project is not None:
            y = project(y)
    return t0 + n * h, y


def as_ivp_fun(rhs: Rhs) -> Callable:
    """Wrap ``rhs(t, tuple)`` as ``f(t, y_array) -> list`` for ``scipy.integrate.solve_ivp``."""

    def fun(t, y):
        return list(rhs(float(t), tuple(float(v) for v in y)))

    return fun


def reference_solution(rhs_for_interval: Callable[[int], Rhs], y0: Sequence[float], dt: float, n_periods: int,
                       rtol: float = 1e-9, atol: Optional[Sequence[float]] = None,
                       project: Optional[Callable[[State], State]] = None) -> list[tuple]:
    """Reference trajectory with scipy Radau, restarted at every control period (zero-order-hold input).

    Parameters
    ----------
    rhs_for_interval : callable
        ``k -> rhs`` giving the right-hand side valid on period k (the held command baked in).
    y0 : sequence of float
        Initial state at t = 0.
    dt : float
        Control period [s]. n_periods: number of periods.
    rtol, atol : float, sequence
        Radau tolerances (atol per state; default 1e-12 for all).
    project : callable, optional
        Same projection as the fixed-step integrator (applied at period ends; a no-op inside bounds).

    Returns
    -------
    list of tuple
        State at the end of every period (length ``n_periods``).
    """
    from scipy.integrate import solve_ivp

    y = tuple(float(v) for v in y0)
    out = []
    if atol is None:
        atol = [1e-12] * len(y)
    for k in range(n_periods):
        sol = solve_ivp(as_ivp_fun(rhs_for_interval(k)), (k * dt, (k + 1) * dt), list(y), method="Radau",
                        rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"Radau failed in period {k}: {sol.message}")
        y = tuple(float(v) for v in sol.y[:, -1])
        if project is not None:
            y = project(y)
        out.append(y)
    return out


def rk4_steps6(rhs: Rhs, t: float, y: State, h: float, n: int,
               project: Optional[Callable[[State], State]] = None) -> tuple[float, State]:
    """:func:`rk4_steps` unrolled for 6-state systems (same arithmetic, same results, ~30 % faster)."""
    t0 = t
    h2 = 0.5 * h
    h6 = h / 6.0
    for k in range(n):
        t = t0 + k * h
        y0, y1, y2, y3, y4, y5 = y
        a0, a1, a2, a3, a4, a5 = rhs(t, y)
        b0, b1, b2, b3, b4, b5 = rhs(t + h2, (y0 + h2 * a0, y1 + h2 * a1, y2 + h2 * a2, y3 + h2 * a3,
                                             y4 + h2 * a4, y5 + h2 * a5))
        c0, c1, c2, c3, c4, c5 = rhs(t + h2, (y0 + h2 * b0, y1 + h2 * b1, y2 + h2 * b2, y3 + h2 * b3,
                                             y4 + h2 * b4, y5 + h2 * b5))
        d0, d1, d2, d3, d4, d5 = rhs(t + h, (y0 + h * c0, y1 + h * c1, y2 + h * c2, y3 + h * c3,
                                            y4 + h * c4, y5 + h * c5))
        y = (y0 + h6 * (a0 + 2.0 * (b0 + c0) + d0), y1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
             y2 + h6 * (a2 + 2.0 * (b2 + c2) + d2), y3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
             y4 + h6 * (a4 + 2.0 * (b4 + c4) + d4), y5 + h6 * (a5 + 2.0 * (b5 + c5) + d5))
        if project is not None:
            y = project(y)
    return t0 + n * h, y
