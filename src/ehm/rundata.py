"""RunData: the time series of one run, filled either by the offline loop or from a bag (no ROS import).

Arrays are indexed [sample, cylinder]. Three time bases: control ticks (``t``), planner ticks
(``t_plan``) and command ticks (``t_cmd``). Everything in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RunData:
    names: tuple[str, ...]
    controller: str = ""
    # control ticks: measurement (actuation) and controller
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))          # measured position [m]
    v: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))          # measured velocity [m/s]
    force: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))      # hydraulic force [N]
    p_head: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))     # [Pa]
    p_rod: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))      # [Pa]
    supply_pressure: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [Pa]
    pump_flow: np.ndarray = field(default_factory=lambda: np.zeros(0))        # [m³/s]
    load_sensing_pressure: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [Pa] (LS circuit)
    head_flow: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # into the head chamber [m³/s]
    rod_flow: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))   # out of the rod chamber [m³/s]
    tipping_moment: np.ndarray = field(default_factory=lambda: np.zeros(0))   # [N m]
    t_ctrl: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ref_x: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))      # controller reference [m]
    ref_v: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    command: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))     # valve command (command_mode)
    command_mode: str = ""                                   # "spool" [-] | "flow" [m³/s] | "velocity" [m/s]
    saturated: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    parameter_names: tuple[str, ...] = ()
    parameter_estimates: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    load_force_estimate: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    # planner ticks
    t_plan: np.ndarray = field(default_factory=lambda: np.zeros(0))
    xp: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    vp: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    ap: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    v_min: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    v_max: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a_min: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a_max: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    # command ticks
    t_cmd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    xd: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    vd: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    pose_desired: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (x, z, pitch) at t_cmd
    t_pose: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pose_measured: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # at t_pose

    @property
    def n(self) -> int:
        return len(self.names)

    def planned_at(self, t: np.ndarray) -> np.ndarray:
        """Planned position x_p propagated (ZOH acceleration) to times ``t`` [s], shape (len(t), n)."""
        if self.t_plan.size == 0:
            return np.full((len(t), self.n), np.nan)
        idx = np.clip(np.searchsorted(self.t_plan, t, side="right") - 1, 0, self.t_plan.size - 1)
        tau = np.maximum(t - self.t_plan[idx], 0.0)[:, None]
        return self.xp[idx] + self.vp[idx] * tau + 0.5 * self.ap[idx] * tau * tau

    def desired_at(self, t: np.ndarray) -> np.ndarray:
        """Desired setpoint x_d held (zero-order) at times ``t`` [s]."""
        if self.t_cmd.size == 0:
            return np.full((len(t), self.n), np.nan)
        idx = np.clip(np.searchsorted(self.t_cmd, t, side="right") - 1, 0, self.t_cmd.size - 1)
        return self.xd[idx]
