"""How close a run came to the machine's bounds, and what the pump budget did (issue 15). SI units.

From a RunData and the planner's nominal machine model (:class:`ehm.planning.machine_model.MachineModel`):

* ``share_of_bound``: per cylinder the largest ẋ_p / v_max and ẋ_p / v_min over the run, with v_min/v_max
  the machine's own section bounds (eq. 1 of :mod:`ehm.planning.machine_bounds`), and against the bounds
  in force at each sample;
* ``violations``: samples where ẋ_p or ẍ_p leave the bounds in force (:func:`ehm.analysis.metrics.bound_violations`),
  where ẋ_p leaves the machine's section bounds, and where the planned pump demand Σ A(dir)|ẋ_p| exceeds Q_max;
* ``pump``: time share with the planned demand at the budget (≥ 99.9 % of Q_max) and with the plant's pump
  at its maximum flow (≥ 99.9 %: the pump saturated);
* ``path``: tool-path error (measured tool point against the desired one at the same time, and against the
  desired path as a curve, i.e. the distance to the nearest point of the path), and per cylinder the lag
  max |x_d − x| (command to measured) and max |x_p − x| (planned to measured).
"""

from __future__ import annotations

import math

import numpy as np

from ehm.analysis.metrics import BOUND_RTOL, bound_violations, tool_path_error

#: A demand / a flow counts as "at the limit" from this share of the limit on.
AT_LIMIT = 0.999


def planned_pump_demand(rd, head_area, rod_area) -> np.ndarray:
    """Σ_i A_i(dir)·|ẋ_p,i| [m³/s] at the planner samples."""
    vp = np.asarray(rd.vp)
    return np.sum(np.where(vp > 0.0, vp * np.asarray(head_area), -vp * np.asarray(rod_area)), axis=1)


def _path_distance(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance [m] of each point (m, 2) to the polyline ``path`` (k, 2)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-30)
    out = np.empty(points.shape[0])
    for j, p in enumerate(points):
        t = np.clip(np.sum((p - a) * ab, axis=1) / L2, 0.0, 1.0)
        c = a + t[:, None] * ab
        out[j] = float(np.min(np.hypot(*(p - c).T)))
    return out


def constraint_report(rd, model, pump_flow_max: float | None = None) -> dict:
    """The figures of the module docstring for run ``rd`` and machine ``model`` (nominal)."""
    vmin, vmax = model.velocity_bounds()
    q_max = model.pump_flow_max if pump_flow_max is None else float(pump_flow_max)
    vp, ap = np.asarray(rd.vp), np.asarray(rd.ap)
    flow = np.asarray(rd.pump_flow)
    out: dict = {"cylinders": {}}
    tol = BOUND_RTOL * 1.0
    for i, name in enumerate(rd.names):
        up = float(np.max(vp[:, i]) / vmax[i])
        down = float(np.min(vp[:, i]) / vmin[i])
        # against the bounds in force where they are open (a flow share of zero closes one side)
        hi_i, lo_i = rd.v_max[:, i], rd.v_min[:, i]
        in_force_up = float(np.max(np.divide(vp[:, i], hi_i, out=np.zeros_like(hi_i), where=hi_i > 0)))
        in_force_down = float(np.max(np.divide(vp[:, i], lo_i, out=np.zeros_like(lo_i), where=lo_i < 0)))
        out["cylinders"][name] = {
            "v_max_machine": float(vmax[i]), "v_min_machine": float(vmin[i]),
            "share_of_v_max": up, "share_of_v_min": down,
            "share_of_bound_in_force_max": max(in_force_up, in_force_down),
            "machine_bound_violations": int(np.count_nonzero((vp[:, i] > vmax[i] * (1 + tol))
                                                             | (vp[:, i] < vmin[i] * (1 + tol)))),
            "max_abs_ap": float(np.max(np.abs(ap[:, i]))),
            "lag_xd_minus_x_max": float(np.max(np.abs(np.interp(rd.t, rd.t_cmd, rd.xd[:, i]) - rd.x[:, i])))
            if rd.t_cmd.size else math.nan,
            "lag_xp_minus_x_max": float(np.max(np.abs(rd.planned_at(rd.t)[:, i] - rd.x[:, i]))),
        }
    demand = planned_pump_demand(rd, model.head_area, model.rod_area)
    out["violations"] = {"in_force": bound_violations(rd),
                         "machine_velocity": sum(c["machine_bound_violations"] for c in out["cylinders"].values()),
                         "pump_budget": int(np.count_nonzero(demand > q_max * (1 + 1e-9)))}
    flow = np.asarray(rd.pump_flow)
    t_plan = float(rd.t_plan[1] - rd.t_plan[0]) if rd.t_plan.size > 1 else 0.0
    dt = float(rd.t[1] - rd.t[0]) if rd.t.size > 1 else 0.0
    out["pump"] = {"q_max": q_max, "planned_demand_max": float(np.max(demand)),
                   "planned_at_budget_time": float(np.count_nonzero(demand >= AT_LIMIT * q_max)) * t_plan,
                   "plant_saturated_time": float(np.count_nonzero(flow >= AT_LIMIT * q_max)) * dt,
                   "plant_flow_max": float(np.max(flow)) if flow.size else math.nan}
    tp = tool_path_error(rd)
    path = {}
    if tp is not None:
        path["time_error_rms"], path["time_error_max"] = tp["rms"], tp["max"]
        sel = np.isfinite(rd.pose_measured[:, 0]) & (rd.t_pose >= rd.t_cmd[0])
        d = _path_distance(rd.pose_measured[sel][::10, :2], rd.pose_desired[:, :2])
        path["path_error_rms"], path["path_error_max"] = float(np.sqrt(np.mean(d * d))), float(np.max(d))
    out["path"] = path
    return out
