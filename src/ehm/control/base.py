"""Common pieces of the motion controllers: the output type with a fault flag and input checking.

Every controller's ``update(ref, meas, dt)`` is called inside a 1 kHz loop and must never raise for
bad data. When the reference, the measurement or ``dt`` is unusable (NaN/inf, wrong length,
non-positive ``dt``) it returns a *neutral* output — command 0 for every cylinder (spool centred,
or zero flow) — with ``ok = False`` and a human-readable ``status``; its internal state (integrators,
parameter estimates) is left untouched by that tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehm.signals import ControlOutput, CylinderMeasurement, Reference

#: Status string of a healthy tick.
STATUS_OK = "ok"


@dataclass
class ControllerOutput(ControlOutput):
    """:class:`~ehm.signals.ControlOutput` plus a fault flag.

    ok : bool
        False when the tick's inputs were unusable and the neutral command (0) was returned.
    status : str
        ``"ok"`` or a description of the fault (e.g. ``"invalid measurement: position not finite"``).
    """

    ok: bool = True
    status: str = STATUS_OK


def _vec(values, n: int, what: str):
    """Return ``values`` as a list of n finite floats, or raise ValueError describing the problem."""
    if values is None:
        raise ValueError(f"{what} missing")
    try:
        a = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{what} not numeric") from None
    if a.size != n:
        raise ValueError(f"{what} has {a.size} entries, expected {n}")
    out = a.tolist()
    if not all(map(math.isfinite, out)):   # a few values at 1 kHz: cheaper than np.isfinite's call
        raise ValueError(f"{what} not finite")
    return out


def read_reference(ref: Reference, n: int):
    """(x_r, ẋ_r, ẍ_r) as lists of n finite floats [m, m/s, m/s²]; ValueError if unusable."""
    if ref is None:
        raise ValueError("invalid reference: missing")
    try:
        return (_vec(getattr(ref, "position", None), n, "reference position"),
                _vec(getattr(ref, "velocity", None), n, "reference velocity"),
                _vec(getattr(ref, "acceleration", None), n, "reference acceleration"))
    except ValueError as exc:
        raise ValueError(f"invalid reference: {exc}") from None


def read_measurement(meas: CylinderMeasurement, n: int, pressures: bool):
    """(x, ẋ[, P1, P2]) as lists of n finite floats [m, m/s, Pa]; ValueError if unusable."""
    if meas is None:
        raise ValueError("invalid measurement: missing")
    try:
        out = [_vec(getattr(meas, "position", None), n, "position"),
               _vec(getattr(meas, "velocity", None), n, "velocity")]
        if pressures:
            out.append(_vec(getattr(meas, "head_pressure", None), n, "head pressure"))
            out.append(_vec(getattr(meas, "rod_pressure", None), n, "rod pressure"))
    except ValueError as exc:
        raise ValueError(f"invalid measurement: {exc}") from None
    return out


def check_dt(dt) -> float:
    """``dt`` as a float > 0 and finite [s]; ValueError otherwise."""
    try:
        d = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"invalid dt: {dt!r}") from None
    if not (math.isfinite(d) and d > 0.0):
        raise ValueError(f"invalid dt: {dt!r} (must be finite and > 0)")
    return d


def neutral_output(n: int, mode: str, status: str, parameter_names=(), estimates=None) -> ControllerOutput:
    """Neutral (zero) command for n cylinders flagged ``ok=False`` with ``status``."""
    p = len(parameter_names)
    est = np.full((n, p), np.nan) if estimates is None else np.array(estimates, dtype=float)
    return ControllerOutput(command=np.zeros(n), mode=mode, saturated=np.zeros(n, dtype=bool),
                            position_error=np.full(n, np.nan), velocity_error=np.full(n, np.nan),
                            parameter_names=tuple(parameter_names), parameter_estimates=est,
                            load_force_estimate=np.full(n, np.nan), ok=False, status=status)


def require_names(names) -> tuple[str, ...]:
    """Names as a non-empty tuple of unique non-empty strings; ValueError otherwise."""
    if isinstance(names, str):
        raise ValueError("names must be a sequence of strings, not a single string")
    t = tuple(names)
    if not t:
        raise ValueError("names must not be empty")
    if any(not isinstance(s, str) or not s for s in t):
        raise ValueError(f"names must be non-empty strings, got {t!r}")
    if len(set(t)) != len(t):
        raise ValueError(f"names must be unique, got {t!r}")
    return t
