"""The planner's nominal model of the machine: what :mod:`ehm.planning.machine_bounds` needs, from data sheets.

Built from the machine files a scenario names (the valve sections' rated flows, the pump, the relief and
compensator pressures, the cylinders' areas, the arm's masses), never from the plant object or the
scenario's ``overrides`` (those are the "true" deviations the plant simulates). Arm only: the single
cylinder rig has no pump model and no tipping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehm.planning.machine_bounds import available_pressure, section_velocity_bounds


@dataclass(frozen=True)
class MachineModel:
    """Nominal machine data [SI] per cylinder (signal order) and the arm's dynamics for masses and tipping.

    Attributes
    ----------
    names : cylinder names
    flow_head, flow_rod : rated compensated meter-in flows P→A / P→B at full spool [m³/s]
    head_area, rod_area : [m²]
    pump_flow_max : the pump's maximum flow [m³/s]
    p_avail : min(pump cut-off, relief) − compensator drop [Pa]
    dynamics : WorkingArmDynamics (nominal) or None (no mass / tipping model)
    """

    names: tuple[str, ...]
    flow_head: tuple[float, ...]
    flow_rod: tuple[float, ...]
    head_area: tuple[float, ...]
    rod_area: tuple[float, ...]
    pump_flow_max: float
    p_avail: float
    dynamics: object = None

    @classmethod
    def from_files(cls, machine_file, hydraulics_file) -> "MachineModel":
        """From an arm machine YAML (geometry, inertia, machine) and its hydraulics YAML."""
        from ehm.config import load_yaml

        return cls.from_mappings(load_yaml(machine_file), load_yaml(hydraulics_file), str(machine_file))

    @classmethod
    def from_mappings(cls, machine: dict, hydraulics: dict, where: str = "the machine data") -> "MachineModel":
        """From the content of an arm machine file (geometry, inertia, machine) and of its hydraulics file
        (a resolved scenario carries both inline: no file is read)."""
        from ehm.config import from_mapping
        from ehm.kinematics.geometry import arm_from_mapping
        from ehm.plant.arm_dynamics import WorkingArmDynamics
        from ehm.plant.load_sensing import LoadSensingParams

        data = hydraulics
        hyd = from_mapping(LoadSensingParams, data.get("hydraulics", data), "hydraulics")
        dyn = WorkingArmDynamics(arm_from_mapping(machine, where))
        cyls = tuple(dyn.cylinders)
        if [s.name for s in hyd.sections] != list(dyn.names):
            raise ValueError(f"hydraulics sections {hyd.names} do not match the arm's cylinders {dyn.names}")
        relief = hyd.pressure_limits.relief_pressure if hyd.pressure_limits.enabled else math.inf
        return cls(names=tuple(dyn.names),
                   flow_head=tuple(s.nominal_flow_head for s in hyd.sections),
                   flow_rod=tuple(s.nominal_flow_rod for s in hyd.sections),
                   head_area=tuple(c.head_area for c in cyls), rod_area=tuple(c.rod_area for c in cyls),
                   pump_flow_max=hyd.pump.max_flow,
                   p_avail=available_pressure(hyd.pump.max_pressure, relief, hyd.compensator.pressure_drop),
                   dynamics=dyn)

    @property
    def n(self) -> int:
        return len(self.names)

    def velocity_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(v_min, v_max) [m/s] of eq. (1)."""
        return section_velocity_bounds(self.flow_head, self.flow_rod, self.head_area, self.rod_area)

    def _q(self, x):
        return self.dynamics.joint_angles(np.asarray(x, dtype=float))

    def moved_mass(self, x) -> np.ndarray:
        """m_i = M_ii(q) / r_i² [kg] at cylinder positions x [m] (eq. 2)."""
        q = self._q(x)
        r = self.dynamics.kinematics.joint_jacobian(q)
        return np.diag(self.dynamics.mass_matrix(q)) / (r * r)

    def tipping_sensitivity(self, x) -> np.ndarray:
        """k_i = ∂M/∂ẍ_i [N·m/(m/s²)] at x [m] (eq. 3): the d'Alembert moment per unit cylinder acceleration."""
        q = self._q(x)
        return self.dynamics.tipping_acceleration_sensitivity(q) / self.dynamics.kinematics.joint_jacobian(q)

    def static_tipping_gradient(self, x) -> np.ndarray:
        """∂M_s/∂x_i (n,) [N] at cylinder positions x [m] (each cylinder moves its own joint: ∂q_i/∂x_i = 1/r_i)."""
        q = self._q(x)
        return self.dynamics.static_tipping_gradient(q) / self.dynamics.kinematics.joint_jacobian(q)

    def static_tipping_moment(self, x) -> float:
        """Static tipping moment M_s(q) [N·m] at cylinder positions x [m] (positive = forward)."""
        return self.dynamics.tipping_moment(self._q(x))
