"""The offline closed loop: the four layers composed without ROS, tick by tick as in the lockstep graph.

Per control tick k (t_k = tick_time(k, period_ns)):

1. ``meas = plant.measure()``                               (actuation publishes /ehm/cylinder_states)
2. on command ticks: ``sp = command.tick(t_k)``             (/ehm/setpoints)
3. on planner ticks: ``planning.set_setpoint``; ``sample = planning.tick(t_k)``; ``control.set_plan``
4. ``ref, out = control.tick(t_k, meas, dt)``                (/ehm/valve_commands, /ehm/controller_state)
5. ``plant.step(out.command, dt)``                           (actuation advances to k+1)

At k = 0 every layer is reset from the first measurement (activation without a jump). The ROS nodes
(`ehm.nodes.*`) call the same layer methods on the same ticks, so the recorded /ehm/cylinder_states of a
lockstep graph run equal this loop's measurements bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ehm.config import ConfigError
from ehm.rundata import RunData
from ehm.sim import build
from ehm.sim.layers import CommandLayer, ControlLayer, PlanningLayer, tick_time
from ehm.sim.scenario import Scenario
from ehm.sim.schedule import layer_specs


@dataclass
class ClosedLoop:
    """All layers of one scenario run, built from the scenario exactly as the nodes build them."""

    scenario: Scenario

    def __post_init__(self):
        sc = self.scenario
        with build.section("plant"):
            self.plant = build.build_plant(sc.plant)
            self.kinematics = build.build_kinematics(sc.plant)
        head, rod = build.cylinder_areas(self.plant)
        self.head_area, self.rod_area = head, rod
        with build.section("command"):
            self.command = CommandLayer(build.build_source(sc, self.kinematics), self.kinematics)
        with build.section("planner"):
            self.planning = PlanningLayer(build.build_planner(sc, head, rod), sc.names, sc.command.reference_hold,
                                          1.0 / sc.rates.command, build.strokes(self.plant))
        with build.section("controller"):
            self.control = ControlLayer(build.build_controller(sc), sc.names)
            plant_mode = getattr(self.plant, "command_mode", None)
            if plant_mode is not None and self.control.mode != plant_mode:
                # the graph's actuation node rejects such commands too (ehm.nodes.wiring.valve_from_msg)
                raise ConfigError("controller.kind", f"{sc.controller.kind} commands '{self.control.mode}' but the "
                                  f"plant takes '{plant_mode}'")
        self.schedule = layer_specs(sc)
        self.period_ns = self.schedule.period_ns
        self.dt = self.period_ns / 1e9
        self.k = 0

    @property
    def n_ticks(self) -> int:
        """Control ticks of the run: t_k for k = 0 .. n_ticks-1 (the last state is at duration)."""
        return self.schedule.n_ticks

    def run(self, progress: Optional[Callable[[float], None]] = None) -> RunData:
        """Run the whole scenario and return its time series."""
        sc = self.scenario
        n, N = len(sc.names), self.n_ticks
        t = np.empty(N + 1)
        X, V, P1, P2, F = (np.empty((N + 1, n)) for _ in range(5))
        sup, pump, tip = np.empty(N + 1), np.empty(N + 1), np.empty(N + 1)
        RX, RV, U, ERR = (np.empty((N, n)) for _ in range(4))
        SAT = np.zeros((N, n), dtype=bool)
        est, load = [], np.full((N, n), np.nan)
        tp, XP, VP, AP, VMIN, VMAX, AMIN, AMAX = [], [], [], [], [], [], [], []
        tc, XD, VD, PD = [], [], [], []
        PM = np.full((N + 1, 3), np.nan)
        pnames = ()
        for k in range(N + 1):
            tk = tick_time(k, self.period_ns)
            meas = self.plant.measure()
            t[k] = tk
            X[k], V[k], P1[k], P2[k] = meas.position, meas.velocity, meas.head_pressure, meas.rod_pressure
            F[k] = meas.head_pressure * self.head_area - meas.rod_pressure * self.rod_area
            sup[k], pump[k] = meas.supply_pressure, meas.pump_flow
            tip[k] = self.plant.tipping_moment() if hasattr(self.plant, "tipping_moment") else 0.0
            pose = self.command.measured_pose(meas)
            if pose is not None:
                PM[k] = (pose.x, pose.z, pose.pitch)
            if k == N:
                break
            if k == 0:
                self.command.reset(meas)
                self.planning.reset(meas)
                self.control.reset(meas)
            if self.schedule["command"].is_tick(k):
                self.command.observe(tk, meas)   # a source monitoring the state (trajectory goals)
                sp = self.command.tick(tk)
                self.planning.set_setpoint(tk, sp)
                tc.append(tk)
                XD.append(sp.position)
                VD.append(sp.velocity)
                PD.append((sp.pose.x, sp.pose.z, sp.pose.pitch) if sp.pose is not None else (np.nan,) * 3)
            if self.schedule["planner"].is_tick(k):
                self.planning.observe(meas, tip[k])   # the planner node: /ehm/cylinder_states + /ehm/hydraulics
                s = self.planning.tick(tk)
                self.control.set_plan(tk, s)
                tp.append(tk)
                XP.append(s.position); VP.append(s.velocity); AP.append(s.acceleration)
                VMIN.append(s.velocity_min); VMAX.append(s.velocity_max)
                AMIN.append(s.acceleration_min); AMAX.append(s.acceleration_max)
            ref, out = self.control.tick(tk, meas, self.dt)
            RX[k], RV[k], U[k], ERR[k] = ref.position, ref.velocity, out.command, out.position_error
            SAT[k] = out.saturated
            pnames = tuple(out.parameter_names)
            est.append(np.asarray(out.parameter_estimates, dtype=float).reshape(n, -1) if pnames else
                       np.zeros((n, 0)))
            if np.size(out.load_force_estimate) == n:
                load[k] = out.load_force_estimate
            self.plant.step(out.command, self.dt)
            if progress is not None and k % 1000 == 0:
                progress(tk)
        arr = lambda lst, w: np.array(lst, dtype=float).reshape(-1, w)  # noqa: E731
        return RunData(
            names=tuple(sc.names), controller=sc.controller.kind, t=t, x=X, v=V, force=F, p_head=P1,
            p_rod=P2, supply_pressure=sup, pump_flow=pump, tipping_moment=tip, t_ctrl=t[:N], ref_x=RX,
            ref_v=RV, command=U, saturated=SAT, parameter_names=pnames,
            parameter_estimates=np.array(est) if est else np.zeros((0, n, 0)), load_force_estimate=load,
            t_plan=np.array(tp), xp=arr(XP, n), vp=arr(VP, n), ap=arr(AP, n), v_min=arr(VMIN, n),
            v_max=arr(VMAX, n), a_min=arr(AMIN, n), a_max=arr(AMAX, n), t_cmd=np.array(tc),
            xd=arr(XD, n), vd=arr(VD, n), pose_desired=arr(PD, 3), t_pose=t,
            pose_measured=PM)


def run_scenario(scenario: Scenario, progress=None) -> RunData:
    """Build and run one scenario offline."""
    return ClosedLoop(scenario).run(progress)
