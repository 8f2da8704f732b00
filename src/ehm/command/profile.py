"""1-D desired trajectories x_d(t), ẋ_d(t) of the single-cylinder rig (seed paper §5.2, Cases 1 and 2).

Two kinds, both C³ (position, velocity, acceleration and jerk continuous) and configured by numbers:

- ``point_to_point``: rest-to-rest moves through ``positions`` [m] (e.g. ``[0.1, 0.4]`` for one move or
  ``[0.1, 0.4, 0.1]`` for out-and-back), each a 7th-order smooth step whose peak velocity is exactly
  ``peak_velocity`` [m/s] (Case 1: 0.23 m/s), with ``dwell`` [s] of rest between moves. The move of
  length D lasts T = 35·D / (16·peak_velocity).
- ``sine``: x_d = offset + amplitude·sin(ω(t − t_start))·s((t − t_start)/ramp_time), with the 7th-order
  smooth step s as a ramp-in (Case 2: a periodic motion during which the 1 kN step at t = 2 s hits).
  Give exactly one of ``period`` [s] or ``peak_velocity`` [m/s] (then ω = peak_velocity/amplitude,
  the peak velocity after the ramp).

Before ``t_start`` the profile rests at its first position; after the last move it rests at the last.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Optional

import numpy as np

from ehm.command.setpoints import Setpoint, check_positions, check_time
from ehm.command.smoothstep import PEAK_SLOPE, smoothstep7

#: Moves shorter than this [m] become a step of zero duration (of < 1 nm) instead of being run with a
#: vanishing duration and an overflowing jerk.
MIN_MOVE = 1e-9

_POINT_TO_POINT_KEYS = ("positions", "peak_velocity", "dwell")
_SINE_KEYS = ("offset", "amplitude", "ramp_time")


@dataclass(frozen=True)
class ProfileParams:
    """Parameters of a 1-D rig profile (scenario YAML section ``command.profile``).

    kind: "point_to_point" or "sine"; stroke: usable stroke of the cylinder [m] (every x_d stays in
    [0, stroke]); name: cylinder name; t_start: start of the motion [s].
    point_to_point: positions [m] (≥ 2 rest positions), peak_velocity [m/s] (> 0), dwell [s] (≥ 0).
    sine: offset [m], amplitude [m] (> 0), ramp_time [s] (> 0), and exactly one of period [s] or
    peak_velocity [m/s].
    Keys not used by the kind must be left out (catches a wrong ``kind``).
    """

    kind: Literal["point_to_point", "sine"]
    stroke: float
    name: str = "cylinder"
    t_start: float = 0.0
    positions: Optional[tuple[float, ...]] = None
    peak_velocity: Optional[float] = None
    dwell: Optional[float] = None
    offset: Optional[float] = None
    amplitude: Optional[float] = None
    period: Optional[float] = None
    ramp_time: Optional[float] = None

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the offending key."""
        if not self.stroke > 0:
            raise ValueError(f"'stroke' must be > 0 [m], got {self.stroke}")
        if not self.name:
            raise ValueError("'name' must be a non-empty cylinder name")
        if not self.t_start >= 0:
            raise ValueError(f"'t_start' must be >= 0 [s], got {self.t_start}")
        if self.kind == "point_to_point":
            self._validate_point_to_point()
        else:
            self._validate_sine()

    def _require(self, keys, kind):
        for key in keys:
            if getattr(self, key) is None:
                raise ValueError(f"'{key}' is required for kind '{kind}'")

    def _forbid(self, keys, kind):
        for key in keys:
            if getattr(self, key) is not None:
                raise ValueError(f"'{key}' is not used by kind '{kind}' (remove it or change 'kind')")

    def _validate_point_to_point(self):
        self._require(_POINT_TO_POINT_KEYS, "point_to_point")
        self._forbid(_SINE_KEYS + ("period",), "point_to_point")
        if len(self.positions) < 2:
            raise ValueError(f"'positions' needs at least 2 entries [m], got {list(self.positions)}")
        for i, p in enumerate(self.positions):
            if not 0.0 <= p <= self.stroke:
                raise ValueError(f"'positions[{i}]' = {p} m is outside the stroke [0, {self.stroke}] m")
        if not self.peak_velocity > 0:
            raise ValueError(f"'peak_velocity' must be > 0 [m/s], got {self.peak_velocity}")
        if not self.dwell >= 0:
            raise ValueError(f"'dwell' must be >= 0 [s], got {self.dwell}")

    def _validate_sine(self):
        self._require(_SINE_KEYS, "sine")
        self._forbid(("positions", "dwell"), "sine")
        if (self.period is None) == (self.peak_velocity is None):
            raise ValueError("kind 'sine' needs exactly one of 'period' [s] or 'peak_velocity' [m/s]")
        if not self.amplitude > 0:
            raise ValueError(f"'amplitude' must be > 0 [m], got {self.amplitude}")
        if self.period is not None and not self.period > 0:
            raise ValueError(f"'period' must be > 0 [s], got {self.period}")
        if self.peak_velocity is not None and not self.peak_velocity > 0:
            raise ValueError(f"'peak_velocity' must be > 0 [m/s], got {self.peak_velocity}")
        if not self.ramp_time > 0:
            raise ValueError(f"'ramp_time' must be > 0 [s], got {self.ramp_time}")
        if not (self.offset - self.amplitude >= 0 and self.offset + self.amplitude <= self.stroke):
            raise ValueError(f"'offset' ± 'amplitude' = [{self.offset - self.amplitude}, "
                             f"{self.offset + self.amplitude}] m leaves the stroke [0, {self.stroke}] m")


class ProfileSource:
    """Setpoint source of the single-cylinder rig: x_d(t), ẋ_d(t) of a C³ profile.

    Parameters
    ----------
    params : ProfileParams
        Validated profile parameters (see :class:`ProfileParams`).

    Attributes
    ----------
    names : tuple of str
        ``(params.name,)``.
    duration : float
        Time [s] at which the motion ends (inf for "sine").

    Raises
    ------
    TypeError
        If ``params`` is not a ProfileParams.
    ValueError
        If ``params`` fails validation.
    """

    def __init__(self, params: ProfileParams):
        if not isinstance(params, ProfileParams):
            raise TypeError(f"params must be a ProfileParams, got {type(params).__name__}")
        params.validate()
        self.params = params
        self.names = (params.name,)
        if params.kind == "point_to_point":
            pos = np.asarray(params.positions, dtype=float)
            self._starts_pos = pos[:-1]
            self._ends_pos = pos[1:]
            self._deltas = np.diff(pos)
            self._durations = np.where(np.abs(self._deltas) < MIN_MOVE, 0.0,
                                       PEAK_SLOPE * np.abs(self._deltas) / params.peak_velocity)
            gaps = self._durations + params.dwell
            self._t0 = params.t_start + np.concatenate(([0.0], np.cumsum(gaps)[:-1]))
            self.duration = float(self._t0[-1] + self._durations[-1])
        else:
            if params.period is not None:
                self._omega = 2.0 * math.pi / params.period
            else:
                self._omega = params.peak_velocity / params.amplitude
            self.duration = math.inf

    def reset(self, measured_positions) -> None:
        """Check the measured rod extension [m] (shape (1,)); the profile itself is fixed in time.

        Raises
        ------
        ValueError
            Wrong length or non-finite values.
        """
        check_positions(measured_positions, 1)

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position x_d [m], velocity ẋ_d [m/s], acceleration ẍ_d [m/s²] and jerk [m/s³] at times ``t`` [s].

        ``t`` may be a scalar or an array (finite); the outputs have its shape (0-d arrays for a scalar).

        Raises
        ------
        ValueError
            If ``t`` is not finite.
        """
        t = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError("time must be finite")
        p = self.params
        if p.kind == "point_to_point":
            x = np.full(t.shape, float(p.positions[0]))
            v = np.zeros(t.shape)
            a = np.zeros(t.shape)
            j = np.zeros(t.shape)
            for t0, T, x0, x1, d in zip(self._t0, self._durations, self._starts_pos, self._ends_pos, self._deltas):
                if T == 0.0:  # a move shorter than MIN_MOVE: a step of < 1 nm
                    x = np.where(t >= t0, x1, x)
                    continue
                tau = (t - t0) / T
                # second half measured back from the end position: x reaches x0 + d exactly
                pos = np.where(tau <= 0.5, x0 + d * smoothstep7(tau, 0), x1 - d * smoothstep7(1.0 - tau, 0))
                pos = np.clip(pos, min(x0, x1), max(x0, x1))
                x = np.where(t >= t0, pos, x)
                v = v + d / T * smoothstep7(tau, 1)
                a = a + d / T ** 2 * smoothstep7(tau, 2)
                j = j + d / T ** 3 * smoothstep7(tau, 3)
            return x, v, a, j
        # sine with a smooth-step ramp-in: x = off + A·sin(ω τ)·r(τ), τ = t − t_start
        tau = np.maximum(t - p.t_start, 0.0)
        w, A, Tr = self._omega, p.amplitude, p.ramp_time
        r = [smoothstep7(tau / Tr, k) / Tr ** k for k in range(4)]
        sn = [np.sin(w * tau), w * np.cos(w * tau), -w ** 2 * np.sin(w * tau), -w ** 3 * np.cos(w * tau)]
        # Leibniz rule for the derivatives of the product sin·r; zero before t_start
        moving = t > p.t_start
        x = p.offset + A * sn[0] * r[0]
        v = np.where(moving, A * (sn[1] * r[0] + sn[0] * r[1]), 0.0)
        a = np.where(moving, A * (sn[2] * r[0] + 2 * sn[1] * r[1] + sn[0] * r[2]), 0.0)
        j = np.where(moving, A * (sn[3] * r[0] + 3 * sn[2] * r[1] + 3 * sn[1] * r[2] + sn[0] * r[3]), 0.0)
        return np.asarray(x, dtype=float), v, a, j

    def sample(self, t: float) -> Setpoint:
        """Discrete setpoint (x_d, ẋ_d) at time ``t`` [s] since the start of the run.

        Raises
        ------
        ValueError
            If ``t`` is not a finite number.
        """
        tf = check_time(t)
        x, v, _, _ = self.evaluate(tf)
        return Setpoint(self.names, np.array([float(x)]), np.array([float(v)]), None, True, "")
