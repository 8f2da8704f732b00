"""Metrics of a run (RunData), as reported by scripts/analyze.py and the demo report. SI units.

Per cylinder: RMS and max of the tracking error x − x_p (controller) and of x_p − x_d (planner), max |ẋ_p|
against its bound, planner bound violations, settling time; tool-path RMS and max error for the arm;
disturbance-recovery figures for a force step (seed Case 2).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ehm.rundata import RunData

#: Relative tolerance of the bound-violation count (the planner guarantees the bounds to round-off).
BOUND_RTOL = 1e-12
#: Settling band |x − x_d_final| [m] for the settling time.
SETTLE_BAND = 5e-4


def _rms(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else math.nan


def _max_abs(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.max(np.abs(a))) if a.size else math.nan


def tracking_error(rd: RunData) -> np.ndarray:
    """x − x_p at the control ticks (x_p propagated from the planner samples), shape (N, n)."""
    return rd.x - rd.planned_at(rd.t)


def planning_error(rd: RunData) -> np.ndarray:
    """x_p − x_d at the planner ticks, x_d linearly interpolated between the 20 Hz setpoints."""
    if rd.t_plan.size == 0 or rd.t_cmd.size == 0:
        return np.zeros((0, rd.n))
    xd = np.column_stack([np.interp(rd.t_plan, rd.t_cmd, rd.xd[:, i]) for i in range(rd.n)])
    return rd.xp - xd


def bound_violations(rd: RunData) -> int:
    """Number of (sample, cylinder) entries where ẋ_p or ẍ_p leaves the bounds in force."""
    if rd.t_plan.size == 0:
        return 0
    tol = lambda b: BOUND_RTOL * np.maximum(np.abs(b), 1.0)  # noqa: E731
    bad = (rd.vp > rd.v_max + tol(rd.v_max)) | (rd.vp < rd.v_min - tol(rd.v_min)) | \
          (rd.ap > rd.a_max + tol(rd.a_max)) | (rd.ap < rd.a_min - tol(rd.a_min))
    return int(np.count_nonzero(bad))


def settling_time(rd: RunData, i: int, band: float = SETTLE_BAND) -> float:
    """Time [s] from the end of the desired motion until |x − x_d(final)| stays within ``band``.

    NaN if the desired trajectory never comes to rest or the band is never kept.
    """
    if rd.t_cmd.size < 2:
        return math.nan
    moving = np.nonzero(np.abs(np.diff(rd.xd[:, i])) > 1e-12)[0]
    t_end = rd.t_cmd[moving[-1] + 1] if moving.size else rd.t_cmd[0]
    final = rd.xd[-1, i]
    outside = np.nonzero(np.abs(rd.x[:, i] - final) > band)[0]
    if outside.size == 0:
        return 0.0
    last_out = outside[-1]
    if last_out >= rd.t.size - 1:
        return math.nan
    return float(max(0.0, rd.t[last_out + 1] - t_end))


def tool_path_error(rd: RunData) -> Optional[dict]:
    """Tool-point error (x, z) of the measured against the desired pose, interpolated in time."""
    if rd.pose_desired.shape[0] < 2 or rd.pose_measured.shape[0] < 2 or not np.all(np.isfinite(rd.pose_desired)):
        return None
    t = rd.t_pose
    sel = (t >= rd.t_cmd[0]) & (t <= rd.t_cmd[-1])
    dx = rd.pose_measured[sel, 0] - np.interp(t[sel], rd.t_cmd, rd.pose_desired[:, 0])
    dz = rd.pose_measured[sel, 1] - np.interp(t[sel], rd.t_cmd, rd.pose_desired[:, 1])
    d = np.hypot(dx, dz)
    q = max(1, d.size // 4)
    return {"rms": _rms(d), "max": _max_abs(d), "final": float(d[-1]) if d.size else math.nan,
            "rms_first_quarter": _rms(d[:q]), "rms_last_quarter": _rms(d[-q:])}


def cylinder_metrics(rd: RunData) -> dict:
    e = tracking_error(rd)
    ep = planning_error(rd)
    out = {}
    for i, name in enumerate(rd.names):
        q = max(1, e.shape[0] // 4)
        m = {
            "rms_x_minus_xp": _rms(e[:, i]),
            "max_x_minus_xp": _max_abs(e[:, i]),
            "final_abs_x_minus_xp": float(abs(e[-1, i])),
            "final_abs_velocity": float(abs(rd.v[-1, i])),   # [m/s]: has the rod settled when the run ends?
            "rms_x_minus_xp_first_quarter": _rms(e[:q, i]),
            "rms_x_minus_xp_last_quarter": _rms(e[-q:, i]),
            "rms_xp_minus_xd": _rms(ep[:, i]) if ep.size else math.nan,
            "max_xp_minus_xd": _max_abs(ep[:, i]) if ep.size else math.nan,
            "max_xp_dot": float(np.max(rd.vp[:, i])) if rd.vp.size else math.nan,
            "min_xp_dot": float(np.min(rd.vp[:, i])) if rd.vp.size else math.nan,
            "v_max_bound": float(np.min(rd.v_max[:, i])) if rd.v_max.size else math.nan,
            "v_min_bound": float(np.max(rd.v_min[:, i])) if rd.v_min.size else math.nan,
            "max_xd_dot": float(np.max(np.abs(np.diff(rd.xd[:, i]) / np.diff(rd.t_cmd))))
            if rd.t_cmd.size > 1 else math.nan,
            "max_xd_dot_exact": float(np.max(np.abs(rd.vd[:, i]))) if rd.vd.size else math.nan,
            "final_abs_xp_minus_xd": float(abs(ep[-1, i])) if ep.size else math.nan,
            "settling_time": settling_time(rd, i),
        }
        out[name] = m
    return out


def disturbance_metrics(rd: RunData, t_step: float, step: float, window: float = 1.0) -> dict:
    """Recovery after a force step of ``step`` [N] at ``t_step`` [s] (seed Case 2), cylinder 0.

    peak_error: max |x − x_p| in [t_step, t_step + window]; recovery_time_10pct: from the peak until |e|
    first falls below 10 % of the peak (NaN if never); below_10pct_fraction: share of the samples from that
    moment to the end that stay below the 10 % band; residual_rms/max: over [t_step + window, end];
    load_estimate_change_at_3s: F̂(3 s) − F̂(t_step−) against the true step.
    """
    e = tracking_error(rd)[:, 0]
    t = rd.t
    after = (t >= t_step) & (t <= t_step + window)
    if not np.any(after):
        return {}
    ia = np.nonzero(after)[0]
    ipk = ia[np.argmax(np.abs(e[ia]))]
    peak = float(abs(e[ipk]))
    below = np.nonzero(np.abs(e[ipk:]) < 0.1 * peak)[0]
    rec, frac = math.nan, math.nan
    if below.size:
        irec = ipk + below[0]
        rec = float(t[irec] - t[ipk])
        frac = float(np.mean(np.abs(e[irec:]) < 0.1 * peak))
    res = {"peak_error": peak, "t_peak": float(t[ipk]), "recovery_time_10pct": rec,
           "below_10pct_fraction": frac,
           "residual_rms": _rms(e[t > t_step + window]),
           "residual_max": _max_abs(e[t > t_step + window])}
    if rd.load_force_estimate.size and np.all(np.isfinite(rd.load_force_estimate[:, 0])):
        tc = rd.t_ctrl
        before = rd.load_force_estimate[np.searchsorted(tc, t_step) - 1, 0]
        at3 = rd.load_force_estimate[min(np.searchsorted(tc, 3.0), tc.size - 1), 0]
        res["load_estimate_before"] = float(before)
        res["load_estimate_at_3s"] = float(at3)
        res["load_estimate_change_at_3s"] = float(at3 - before)
        res["load_estimate_error_at_3s_pct"] = float(100.0 * abs((at3 - before) - step) / abs(step))
    return res


def run_metrics(rd: RunData) -> dict:
    out = {"controller": rd.controller, "names": list(rd.names), "duration": float(rd.t[-1]),
           "bound_violations": bound_violations(rd), "cylinders": cylinder_metrics(rd)}
    tp = tool_path_error(rd)
    if tp is not None:
        out["tool_path"] = tp
    if rd.tipping_moment.size and np.any(rd.tipping_moment != 0):
        out["tipping_moment_max"] = float(np.max(rd.tipping_moment))
        out["tipping_moment_min"] = float(np.min(rd.tipping_moment))
    if rd.p_head.size:
        out["pressure_min"] = float(min(np.min(rd.p_head), np.min(rd.p_rod)))
        out["pressure_max"] = float(max(np.max(rd.p_head), np.max(rd.p_rod)))
    return out


def actuation_metrics(rd: RunData) -> dict:
    """Per cylinder: share of control ticks with a saturated command, largest |command| (in the run's
    command unit: spool [-] or flow [m³/s]), and the head/rod pressure ranges [Pa]."""
    out = {}
    for i, name in enumerate(rd.names):
        m = {}
        if rd.saturated.size:
            m["saturated_fraction"] = float(np.mean(rd.saturated[:, i]))
        if rd.command.size:
            m["max_abs_command"] = _max_abs(rd.command[:, i])
        if rd.p_head.size:
            m["head_pressure_min"], m["head_pressure_max"] = float(np.min(rd.p_head[:, i])), float(np.max(rd.p_head[:, i]))
            m["rod_pressure_min"], m["rod_pressure_max"] = float(np.min(rd.p_rod[:, i])), float(np.max(rd.p_rod[:, i]))
        out[name] = m
    if rd.pump_flow.size and np.any(rd.pump_flow != 0):
        out["pump_flow_max"] = float(np.max(rd.pump_flow))
    return out


def parameter_metrics(rd: RunData, theta_true: np.ndarray) -> dict:
    """θ̂ against the plant's true θ(t) (``theta_true`` at ``rd.t_ctrl``, shape (N, 6)), cylinder 0:
    final θ̂, final θ and the relative error |θ̂ − θ|/|θ| at the end of the run, per parameter name."""
    est = rd.parameter_estimates
    if est.size == 0 or theta_true is None or theta_true.shape[0] != est.shape[0]:
        return {}
    out = {}
    for j, name in enumerate(rd.parameter_names[:theta_true.shape[1]]):
        e, t = float(est[-1, 0, j]), float(theta_true[-1, j])
        out[name] = {"final_estimate": e, "final_true": t,
                     "final_relative_error": abs(e - t) / abs(t) if t != 0 else math.nan}
    return out
