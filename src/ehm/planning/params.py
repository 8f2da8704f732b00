"""Parameters of the trajectory-planning layer (loaded from config with ``ehm.config``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from ehm.jit import check_backend
from ehm.planning.nonlinear_filter import check_limits


@dataclass(frozen=True)
class PlannerParams:
    """Planner configuration, one tuple entry per cylinder.

    Attributes
    ----------
    period : float
        Planner sample time T [s] (> 0), e.g. 0.01 for 100 Hz.
    v_min, v_max : tuple of float
        Velocity bounds [m/s], v_min < 0 < v_max.
    a_min, a_max : tuple of float
        Acceleration bounds [m/s²], a_min < 0 < a_max.
    synchronised : bool
        Straight-line, simultaneous-arrival set-point moves (default False).
    pump_flow_max : float or None
        Pump flow budget Q_max [m³/s]; None disables the coupling.
    head_area, rod_area : tuple of float
        Head-side and rod-side piston areas [m²] per cylinder; required when pump_flow_max is set.
    backend : str
        "auto" (default), "python" or "numba": see :class:`NonlinearFilterPlanner`.
    """

    period: float
    v_min: tuple[float, ...]
    v_max: tuple[float, ...]
    a_min: tuple[float, ...]
    a_max: tuple[float, ...]
    synchronised: bool = False
    pump_flow_max: Optional[float] = None
    head_area: tuple[float, ...] = ()
    rod_area: tuple[float, ...] = ()
    backend: str = "auto"

    def validate(self) -> None:
        """Raise ValueError for inconsistent or out-of-range values (message names the field)."""
        if not (math.isfinite(self.period) and self.period > 0.0):
            raise ValueError(f"period must be > 0 [s], got {self.period}")
        n = len(self.v_min)
        if n == 0:
            raise ValueError("v_min must have one entry per cylinder (got none)")
        for name in ("v_max", "a_min", "a_max"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} entries, v_min has {n}")
        for name in ("v_min", "v_max", "a_min", "a_max", "head_area", "rod_area"):
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        check_limits(self.v_min, self.v_max, self.a_min, self.a_max)
        check_backend(self.backend)
        if self.pump_flow_max is not None:
            if not (math.isfinite(self.pump_flow_max) and self.pump_flow_max > 0.0):
                raise ValueError(f"pump_flow_max must be > 0 [m³/s], got {self.pump_flow_max}")
            for name in ("head_area", "rod_area"):
                areas = getattr(self, name)
                if len(areas) != n:
                    raise ValueError(f"{name} needs {n} entries when pump_flow_max is set, got {len(areas)}")
                if not all(a > 0.0 for a in areas):
                    raise ValueError(f"{name} must be > 0 [m²], got {areas}")
