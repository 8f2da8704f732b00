"""The planner under the machine's own bounds, recomputed every planner tick (issue 15, items 1, 2, 4).

:class:`MachineConstrainedPlanner` wraps a nonlinear-filter planner (second order
:class:`~ehm.planning.nonlinear_filter.NonlinearFilterPlanner` or third order
:class:`~ehm.planning.jerk_filter.JerkFilterPlanner`) and has the same step API. Before each step it
sets the bounds in force to the tightest of

* the configured caps (the scenario's v_min … a_max, a hand-set outer envelope),
* the sections' velocity bounds, eq. (1) of :mod:`ehm.planning.machine_bounds` (the pump's share is the
  inner planner's flow budget),
* the force-margin acceleration bounds, eq. (2), from the last observed chamber pressures,
* the tipping acceleration bounds, eq. (3), from the last observed tipping moment (when a reserve is set),
* the operator's limit (:class:`OperatorLimit`: a speed scale and/or speed caps), which can only tighten.

The static tipping constraint is a reference governor (:class:`TippingGovernor`): the reference handed
to the inner planner is moved back along the segment from the planned position towards the reference
until the predicted static moment keeps the reserve. That is the counterweight task of seed §5.1 done
as a planner constraint: the counterweight stays where the machine description holds it.

:meth:`observe` takes the hydraulic and cylinder state of the tick (a CylinderMeasurement with the
chamber pressures, and the tipping moment of /ehm/hydraulics); the offline loop and the planner node
call it with the same values on the same ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ehm.planning.machine_bounds import (Envelope, force_margin_acceleration_bounds,
                                         tipping_acceleration_bounds)


@dataclass(frozen=True)
class MachineBoundsParams:
    """Options of the machine-derived bounds.

    acceleration_floor : smallest authority left on a side whose margin is used up [m/s²] (> 0)
    tipping_reserve : required stability reserve −M ≥ M_r [N·m] (≥ 0); None: no tipping constraint
    governor_iterations : bisection steps of the reference governor (λ resolution 2^-n)
    """

    acceleration_floor: float = 1e-3
    tipping_reserve: Optional[float] = None
    governor_iterations: int = 14

    def validate(self) -> None:
        if not (math.isfinite(self.acceleration_floor) and self.acceleration_floor > 0.0):
            raise ValueError(f"acceleration_floor must be > 0 [m/s²], got {self.acceleration_floor}")
        if self.tipping_reserve is not None and not (math.isfinite(self.tipping_reserve)
                                                     and self.tipping_reserve >= 0.0):
            raise ValueError(f"tipping_reserve must be >= 0 [N m], got {self.tipping_reserve}")
        if not (isinstance(self.governor_iterations, int) and 1 <= self.governor_iterations <= 60):
            raise ValueError(f"governor_iterations must be an integer in [1, 60], got {self.governor_iterations}")


@dataclass(frozen=True)
class OperatorLimit:
    """A run-time limit on the planned speed from an operator or a safety layer (e.g. 0.5 near people).

    speed_scale : factor in (0, 1] applied to both velocity bounds of every cylinder
    speed_cap : () or one cap per cylinder [m/s] (> 0, inf = none): |ẋ_p| ≤ cap in both directions

    Only tightens: the bounds in force are the machine's scaled by speed_scale and then capped.
    """

    speed_scale: float = 1.0
    speed_cap: tuple[float, ...] = ()

    def validated(self, n: int) -> "OperatorLimit":
        """This limit, checked for n cylinders (ValueError naming the field otherwise)."""
        s = self.speed_scale
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and 0.0 < s <= 1.0):
            raise ValueError(f"speed_scale must be a number in (0, 1], got {s!r} (a limit can only slow down)")
        caps = tuple(self.speed_cap)
        if caps and len(caps) != n:
            raise ValueError(f"speed_cap needs {n} entries (one per cylinder) or none, got {len(caps)}")
        for c in caps:
            if isinstance(c, bool) or not isinstance(c, (int, float)) or not c > 0.0:
                raise ValueError(f"speed_cap entries must be > 0 [m/s] (inf: no cap), got {list(caps)}")
        return OperatorLimit(float(s), tuple(float(c) for c in caps))

    def apply(self, env: Envelope) -> Envelope:
        """The envelope with its velocity bounds scaled and capped (never widened)."""
        n = len(env.v_min)
        caps = self.speed_cap or (math.inf,) * n
        return Envelope(tuple(max(v * self.speed_scale, -c) for v, c in zip(env.v_min, caps)),
                        tuple(min(v * self.speed_scale, c) for v, c in zip(env.v_max, caps)),
                        env.a_min, env.a_max)


class TippingGovernor:
    """Reference governor for the static tipping moment.

    The predicted static moment at cylinder positions x is the model's M_s(x) corrected by the last
    measured offset, M̂(x) = M_s(x) + (M_meas − M_s(x_meas)) (unknown payload or counterweight errors
    seen by the measurement shift the prediction). The planner moves each axis on its own from the
    planned position x_p towards the reference without overshoot, so it stays in the box spanned by x_p,
    the reference and the point x_s where braking now would stop each axis; a reference is admissible if
    the worst corner of that box (each axis at the end where M̂ rises, from the sign of ∂M̂/∂x_i at x_p)
    keeps M̂ ≤ −M_r. :meth:`govern` returns the reference when it is admissible; otherwise
    x_p + λ(x_d − x_p) with the largest admissible λ in [0, 1) found by bisection (λ = 0: hold).
    """

    def __init__(self, model, reserve: float, iterations: int = 14):
        self.model = model
        self.reserve = float(reserve)
        self.iterations = int(iterations)
        self.offset = 0.0
        self.active = False

    def observe(self, position, tipping_moment: float) -> None:
        self.offset = float(tipping_moment) - self.model.static_tipping_moment(position)

    def predicted(self, x) -> float:
        """M̂(x) [N·m]."""
        return self.model.static_tipping_moment(x) + self.offset

    def admissible(self, x) -> bool:
        return self.predicted(x) <= -self.reserve

    def _rising(self, x) -> np.ndarray:
        """+1 where M̂ rises with x_i at x, −1 where it falls (the analytic gradient: one joint-angle solve
        instead of one tipping moment per axis)."""
        return np.where(self.model.static_tipping_gradient(x) >= 0.0, 1.0, -1.0)

    def govern(self, planned, reference, stop=None) -> tuple[np.ndarray, bool]:
        """(governed reference [m], whether it differs from ``reference``); ``stop``: where braking now
        would stop each axis [m] (default: the planned position)."""
        xd = np.asarray(reference, dtype=float)
        xp = np.asarray(planned, dtype=float)
        xs = xp if stop is None else np.asarray(stop, dtype=float)
        rising = self._rising(xp)
        lo0, hi0 = np.minimum(xp, xs), np.maximum(xp, xs)

        def ok(x):
            corner = np.where(rising > 0, np.maximum(hi0, x), np.minimum(lo0, x))
            return self.admissible(corner)

        if ok(xd):
            self.active = False
            return xd, False
        self.active = True
        if not ok(xp):
            return xp, True
        lo, hi = 0.0, 1.0
        for _ in range(self.iterations):
            mid = 0.5 * (lo + hi)
            if ok(xp + mid * (xd - xp)):
                lo = mid
            else:
                hi = mid
        return xp + lo * (xd - xp), True


class MachineConstrainedPlanner:
    """A planner whose bounds are the machine's, recomputed every step (see the module docstring).

    Parameters
    ----------
    inner : planner with ``set_limits``, ``step``, ``reset``, ``position``, ``velocity``, ``limits``
    model : MachineModel (nominal data)
    caps : Envelope, the configured outer bounds (v_min < 0 < v_max, a_min < 0 < a_max)
    params : MachineBoundsParams
    """

    def __init__(self, inner, model, caps: Envelope, params: MachineBoundsParams = MachineBoundsParams()):
        params.validate()
        self.inner = inner
        self.model = model
        self.params = params
        self.n_axes = inner.n_axes
        self.period = inner.period
        if model.n != self.n_axes:
            raise ValueError(f"machine model has {model.n} cylinders, planner has {self.n_axes}")
        self.caps = caps
        #: state-independent envelope: caps ∩ section velocities (what a goal may be checked against)
        self.static_envelope = static_envelope(caps, model)
        self.operator_limit = OperatorLimit()
        self.governor = (TippingGovernor(model, params.tipping_reserve, params.governor_iterations)
                         if params.tipping_reserve is not None and model.dynamics is not None else None)
        self._obs = None
        self.envelope = self.static_envelope
        self.inner.set_limits(*self._as_lists(self.envelope))

    @staticmethod
    def _as_lists(env: Envelope):
        return list(env.v_min), list(env.v_max), list(env.a_min), list(env.a_max)

    # ---------------------------------------------------------------- inputs
    def observe(self, measurement, tipping_moment: float = 0.0) -> None:
        """The hydraulic and cylinder state of this tick: positions [m], chamber pressures [Pa] (a
        CylinderMeasurement) and the tipping moment [N·m]. ValueError for non-finite values (the last
        good observation is kept)."""
        x = np.asarray(measurement.position, dtype=float)
        ph = np.asarray(measurement.head_pressure, dtype=float)
        pr = np.asarray(measurement.rod_pressure, dtype=float)
        for name, arr in (("position", x), ("head_pressure", ph), ("rod_pressure", pr)):
            if arr.size != self.n_axes or not np.all(np.isfinite(arr)):
                raise ValueError(f"observed {name} must be {self.n_axes} finite values, got {arr.tolist()}")
        if not math.isfinite(tipping_moment):
            raise ValueError(f"observed tipping moment must be finite [N m], got {tipping_moment}")
        self._obs = (x, ph, pr, float(tipping_moment))

    def set_operator_limit(self, limit: OperatorLimit) -> None:
        """Take a run-time speed limit from the next step on. ValueError (limit in force kept) if invalid."""
        if not isinstance(limit, OperatorLimit):
            raise ValueError(f"expected an OperatorLimit, got {type(limit).__name__}")
        self.operator_limit = limit.validated(self.n_axes)

    # ---------------------------------------------------------------- bounds
    def machine_envelope(self) -> Envelope:
        """The bounds of the next step before the operator's limit: static envelope ∩ eq. (2) ∩ eq. (3)."""
        env = self.static_envelope
        if self._obs is None or self.model.dynamics is None:
            return env
        x, ph, pr, tip = self._obs
        floor = self.params.acceleration_floor
        m = self.model.moved_mass(x)
        a_lo, a_hi = force_margin_acceleration_bounds(self.model.p_avail, ph, pr, self.model.head_area,
                                                      self.model.rod_area, m, floor)
        env = env.tighter(Envelope(env.v_min, env.v_max, tuple(a_lo), tuple(a_hi)))
        if self.params.tipping_reserve is not None:
            k = self.model.tipping_sensitivity(x)
            # the accelerations may use the whole measured margin −M (the governor keeps −M ≥ M_r
            # statically, so at its boundary M_r is what braking can spend)
            t_lo, t_hi = tipping_acceleration_bounds(tip, 0.0, k, floor)
            env = env.tighter(Envelope(env.v_min, env.v_max, tuple(t_lo), tuple(t_hi)))
        return env

    def update_bounds(self) -> Envelope:
        """Recompute the bounds in force and hand them to the inner planner (called by :meth:`step`)."""
        env = self.operator_limit.apply(self.machine_envelope())
        if env != self.envelope:
            self.inner.set_limits(*self._as_lists(env))
            self.envelope = env
        if self.governor is not None and self._obs is not None:
            self.governor.observe(self._obs[0], self._obs[3])
        return env

    # ---------------------------------------------------------------- planner API
    def step(self, target, target_velocity=0.0, target_acceleration=0.0):
        self.update_bounds()
        if self.governor is not None:
            v = self.inner.velocity
            a_lo, a_hi = np.asarray(self.envelope.a_min), np.asarray(self.envelope.a_max)
            # where braking from the next step on would stop: one step at v, the discrete braking's
            # extra half step, then v²/(2|a|) (second-order stop)
            stop = self.inner.position + 1.5 * self.period * v + np.where(v > 0, v * v / (2.0 * -a_lo),
                                                                           -v * v / (2.0 * a_hi))
            xd, governed = self.governor.govern(self.inner.position, np.broadcast_to(
                np.asarray(target, dtype=float), (self.n_axes,)), stop)
            if governed:
                return self.inner.step(xd, 0.0, 0.0)
        return self.inner.step(target, target_velocity, target_acceleration)

    def reset(self, position, velocity=0.0) -> None:
        self.inner.reset(position, velocity)

    def set_limits(self, *args, **kwargs) -> None:
        raise ValueError("the bounds of a machine-constrained planner are derived from the machine; use "
                         "set_operator_limit() to tighten them")

    @property
    def limits(self):
        return self.inner.limits

    @property
    def position(self) -> np.ndarray:
        return self.inner.position

    @property
    def velocity(self) -> np.ndarray:
        return self.inner.velocity

    @property
    def flow_budget(self):
        return getattr(self.inner, "flow_budget", None)


def static_envelope(caps: Envelope, model) -> Envelope:
    """caps ∩ the sections' velocity bounds (eq. 1): the bounds that do not depend on the state."""
    vmin, vmax = model.velocity_bounds()
    return caps.tighter(Envelope(tuple(vmin.tolist()), tuple(vmax.tolist()), caps.a_min, caps.a_max))


def wrap_planner(params, planner_cfg, model=None):
    """The planner a scenario's ``planner`` section asks for: second or third order (``order``), under the
    machine's bounds when ``bounds: machine`` (``model`` is then the MachineModel)."""
    from ehm.planning.jerk_filter import JerkFilterPlanner
    from ehm.planning.nonlinear_filter import NonlinearFilterPlanner

    if planner_cfg.order == 3:
        inner = JerkFilterPlanner.from_params(params, planner_cfg.j_min, planner_cfg.j_max)
    else:
        inner = NonlinearFilterPlanner.from_params(params)
    if planner_cfg.bounds != "machine":
        return inner
    return MachineConstrainedPlanner(inner, model, envelope_of(planner_cfg),
                                     MachineBoundsParams(tipping_reserve=planner_cfg.tipping_reserve))


def envelope_of(planner_cfg) -> Envelope:
    """The configured caps of a scenario's planner section as an Envelope."""
    return Envelope(*(tuple(float(v) for v in getattr(planner_cfg, k)) for k in ("v_min", "v_max", "a_min", "a_max")))


#: Node parameters of the live limit input (the planner node): name -> what it sets.
LIMIT_PARAMETERS = {"limits.speed_scale": "speed_scale", "limits.speed_cap": "speed_cap"}


def updated_operator_limit(current: OperatorLimit, n: int, changes: dict) -> OperatorLimit:
    """``current`` with the changed live-limit parameters (keys of :data:`LIMIT_PARAMETERS`: a speed scale in
    (0, 1]; speed caps [m/s], one per cylinder, > 0, inf = no cap), validated for n cylinders. ValueError
    (naming the parameter) for bad values; unknown keys are ignored."""
    scale, caps = current.speed_scale, current.speed_cap
    for name, value in changes.items():
        field_ = LIMIT_PARAMETERS.get(name)
        if field_ == "speed_scale":
            scale = value
        elif field_ == "speed_cap":
            try:
                caps = tuple(value)
            except TypeError:
                raise ValueError(f"live limit rejected ({name} must be a list of {n} speeds [m/s], got {value!r}); "
                                 "the limit in force stays") from None
    try:
        return OperatorLimit(scale, caps).validated(n)
    except ValueError as exc:
        raise ValueError(f"live limit rejected ({exc}); the limit in force stays") from None
