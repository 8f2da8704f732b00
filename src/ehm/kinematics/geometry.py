"""Machine geometry shared by the kinematics (command layer) and the plant (actuation layer).

All lengths in metres. A cylinder's *position* x is its rod extension from fully retracted
(DESIGN.md), so its pin-to-pin length is ``retracted_length + x`` with 0 <= x <= stroke.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class CylinderGeometry:
    """Dimensions of one single-rod cylinder.

    bore: piston diameter [m]; rod: rod diameter [m]; stroke: usable stroke [m];
    retracted_length: pin-to-pin length at x = 0 [m] (0 for a rig without pins).
    """

    bore: float
    rod: float
    stroke: float
    retracted_length: float = 0.0

    def validate(self) -> None:
        if not (self.bore > 0 and self.rod > 0 and self.stroke > 0):
            raise ValueError(f"bore, rod and stroke must be > 0 (got {self.bore}, {self.rod}, {self.stroke})")
        if self.rod >= self.bore:
            raise ValueError(f"rod diameter {self.rod} must be smaller than the bore {self.bore}")
        if self.retracted_length < 0:
            raise ValueError(f"retracted_length must be >= 0, got {self.retracted_length}")

    def __post_init__(self):
        self.validate()

    @property
    def head_area(self) -> float:
        """Piston (head-side) area A1 [m²]."""
        return math.pi * self.bore ** 2 / 4.0

    @property
    def rod_area(self) -> float:
        """Annulus (rod-side) area A2 [m²]."""
        return math.pi * (self.bore ** 2 - self.rod ** 2) / 4.0
