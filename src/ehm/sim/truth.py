"""The plant's true values of what a controller estimates, from a scenario (no ROS import).

For analysis only: the controller node publishes them beside θ̂ in /ehm/controller_state
(``parameter_true``), so a bag shows the estimate and its truth side by side (seed Fig. 5.4). The law
itself never sees them (its nominal model is its data sheet, ``config/control/*.yaml``).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ehm.analysis.truth import nominal_flow_gain_of, true_theta
from ehm.sim.scenario import Scenario


class TrueParameters:
    """θ(t) of a scenario's plant for its controller's parameter vector, or nothing where it has none.

    Defined for the single-cylinder rig under ARC/DRC (θ = [1/m, b_v/m, b_c/m, F_dn(t)/m, βe, βe·C_i,
    βe·k_v], ``ehm.analysis.truth.true_theta``; k_v against the controller's data-sheet kq1). ``at(t)``
    returns shape (n, 7) or None.
    """

    def __init__(self, scenario: Scenario):
        from ehm.sim import build

        self._plant = None
        if scenario.plant.kind == "cylinder" and scenario.controller.kind in ("arc", "drc"):
            try:
                self._plant = build.plant_mapping(scenario.plant)
                self._kq = nominal_flow_gain_of(scenario.controller.params())
                self._base = true_theta(self._plant, 0.0, None, self._kq)      # F_ext = 0
                self._mass = float(self._plant["mass"])
                self._profile = None
                if scenario.plant.force_profile:
                    from ehm.plant.force_profile import ForceProfile

                    self._profile = ForceProfile.from_mapping(list(scenario.plant.force_profile))
            except (KeyError, TypeError, ValueError):
                self._plant = None

    @property
    def known(self) -> bool:
        return self._plant is not None

    def at(self, t: float) -> Optional[np.ndarray]:
        """θ(t) per cylinder, shape (1, 7) [SI, see ehm.analysis.truth], or None."""
        if self._plant is None:
            return None
        th = self._base.copy()
        if self._profile is not None:
            th[0, 3] += float(self._profile(float(t))) / self._mass
        return th
