"""External force profiles F_ext(t) acting on a cylinder rod (seed Case 2: a 1 kN step at t = 2 s).

Sign convention: a positive force pushes the rod OUT (same direction as positive x and as
P_head·A_head). A profile is a sum of components, each a step, a ramp or a sine:

- ``step``:  F = amplitude for t ≥ start_time (0 before).
- ``ramp``:  F rises linearly from 0 at start_time to ``amplitude`` at start_time + duration, then holds.
- ``sine``:  F = amplitude·sin(2π·frequency·(t − start_time) + phase) for t ≥ start_time (0 before).

Every component is switched off again for t ≥ end_time if ``end_time`` is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, Mapping, Optional, Sequence

from ehm.config import from_mapping

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ForceComponent:
    """One term of a :class:`ForceProfile`.

    kind: "step" | "ramp" | "sine". amplitude [N]. start_time [s] (≥ 0). duration [s]: ramp rise time
    (> 0 for a ramp, ignored otherwise). frequency [Hz] (≥ 0, sine only). phase [rad] (sine only).
    end_time [s] or None: the component is 0 for t ≥ end_time.
    """

    kind: Literal["step", "ramp", "sine"]
    amplitude: float
    start_time: float = 0.0
    duration: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    end_time: Optional[float] = None

    def validate(self) -> None:
        for name in ("amplitude", "start_time", "duration", "frequency", "phase"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        if self.kind not in ("step", "ramp", "sine"):
            raise ValueError(f"kind must be step, ramp or sine, got {self.kind!r}")
        if self.start_time < 0:
            raise ValueError(f"start_time must be >= 0 s, got {self.start_time}")
        if self.kind == "ramp" and not self.duration > 0:
            raise ValueError(f"a ramp needs duration > 0 s, got {self.duration}")
        if self.frequency < 0:
            raise ValueError(f"frequency must be >= 0 Hz, got {self.frequency}")
        if self.end_time is not None and not (math.isfinite(self.end_time) and self.end_time > self.start_time):
            raise ValueError(f"end_time must be finite and > start_time, got {self.end_time}")

    def __post_init__(self):
        self.validate()

    def __call__(self, t: float) -> float:
        """Force [N] of this component at time t [s]."""
        if t < self.start_time or (self.end_time is not None and t >= self.end_time):
            return 0.0
        if self.kind == "step":
            return self.amplitude
        if self.kind == "ramp":
            s = (t - self.start_time) / self.duration
            return self.amplitude * (s if s < 1.0 else 1.0)
        return self.amplitude * math.sin(_TWO_PI * self.frequency * (t - self.start_time) + self.phase)


@dataclass(frozen=True)
class ForceProfile:
    """Sum of :class:`ForceComponent` terms; ``profile(t)`` returns the rod force [N] (positive pushes out).

    Build from YAML with :meth:`from_mapping` (``{"components": [{"kind": "step", ...}, ...]}``) or from a
    plain list of component mappings. An empty profile is identically zero.
    """

    components: tuple[ForceComponent, ...] = ()

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> "ForceProfile":
        """Build a profile from ``{"components": [...]}`` or a list of component mappings.

        Raises
        ------
        ehm.config.ConfigError
            Naming the offending key for missing/unknown/mistyped/out-of-range values.
        """
        if isinstance(data, (list, tuple)):
            data = {"components": list(data)}
        return from_mapping(cls, data)

    @classmethod
    def step(cls, amplitude: float, start_time: float) -> "ForceProfile":
        """A single step of ``amplitude`` [N] at ``start_time`` [s] (seed Case 2: 1000 N at 2 s)."""
        return cls((ForceComponent("step", amplitude, start_time),))

    def __call__(self, t: float) -> float:
        """Total external force [N] at time t [s]."""
        f = 0.0
        for c in self.components:
            f += c(t)
        return f
