"""Figures of recorded runs (matplotlib, Agg backend): the seed paper's Figs. 5.3–5.6 and generic ones.

Every figure is saved in each of ``formats`` (default PNG at 150 dpi and SVG; PDF on request) under
the same stem. Figures and what they show (SI units, positions and errors in mm):

- :func:`fig_constrained` (5.3): x_d (20 Hz setpoints), x_p (100 Hz), x; ẋ_d, ẋ_p, ẋ with the velocity
  bounds in force; the tracking error x − x_p [mm].
- :func:`fig_disturbance` (5.4): x_p and x of every run; x − x_p [mm]; the load estimate F̂_dn against
  the true load F_dn(t) of the plant; the head and rod chamber pressures. The first run (C1) is drawn
  last, thin and solid, over wider dashed traces of the others, so neither hides the other.
- :func:`fig_parameters` (5.4): θ̂ (the six estimates of seed §4.1) of every run against the true θ(t)
  of the plant (``ehm.analysis.truth``); a run without adaptation (C2) shows its fixed nominal values.
- :func:`fig_arm_cylinders` (5.5): per cylinder x_d, x_p, x and x − x_p [mm] of every run.
- :func:`fig_tool_path` (5.6): the tool point's path against the desired square, with the start and
  the direction of travel marked; the path error |p − p_d| [mm] over time.
- :func:`fig_actuation`: valve commands per cylinder with the command limit and the saturated ticks
  marked; head/rod chamber pressures (and the supply pressure); on a load-sensing circuit the pump flow
  and the pump and LS pressures; the tipping moment where it is modelled.
- :func:`fig_overview`: any run: x_p and x, x − x_p [mm] of every cylinder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ehm.analysis.metrics import tracking_error  # noqa: E402
from ehm.analysis.truth import THETA_SYMBOLS, THETA_UNITS  # noqa: E402
from ehm.rundata import RunData  # noqa: E402

MM = 1e3
MPA = 1e-6
LPM = 6e4          # m³/s -> L/min
#: Raster resolution of PNG output [dpi].
PNG_DPI = 150
DEFAULT_FORMATS = ("png", "svg")
FORMATS = ("png", "svg", "pdf")
#: Colours of the runs (first = C1) and of the head/rod chambers.
RUN_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple")
HEAD, ROD = "tab:blue", "tab:orange"


def check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    fmts = tuple(str(f).lower().lstrip(".") for f in formats)
    bad = [f for f in fmts if f not in FORMATS]
    if bad or not fmts:
        raise ValueError(f"figure formats must be some of {FORMATS}, got {list(formats)}")
    return fmts


def _save(fig, stem: Path, formats: Sequence[str] = DEFAULT_FORMATS, tight: bool = True) -> list[Path]:
    """Save ``fig`` as ``stem.<fmt>`` for each format; returns the paths."""
    if tight:
        fig.tight_layout()
    out = []
    for fmt in check_formats(formats):
        p = Path(stem).with_suffix(f".{fmt}")
        fig.savefig(p, dpi=PNG_DPI if fmt == "png" else None)
        out.append(p)
    plt.close(fig)
    return out


def _style(i: int, n_runs: int) -> dict:
    """Line style of run ``i``: the first run (C1) thin, solid and on top; the others wider, dashed below."""
    if i == 0:
        return {"color": RUN_COLOURS[0], "lw": 1.1, "ls": "-", "zorder": 3}
    return {"color": RUN_COLOURS[i % len(RUN_COLOURS)], "lw": 2.2, "ls": "--", "alpha": 0.8, "zorder": 2}


def _label(label: str, rd: RunData) -> str:
    return f"{label} ({rd.controller})" if rd.controller and rd.controller != label else label


def _finish(ax, ylabel: str, legend: bool = True):
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)


def _mark_step(axes, t_step: Optional[float]):
    if t_step is not None:
        for a in axes:
            a.axvline(t_step, color="k", lw=0.8, ls=":", alpha=0.7)


# --- seed figures ----------------------------------------------------------------------------------------
def fig_constrained(rd: RunData, stem: Path, formats=DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """Fig. 5.3: positions, velocities with bounds, and the tracking error x − x_p [mm] (cylinder 0)."""
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True,
                                     gridspec_kw={"height_ratios": [1.2, 1.2, 0.8]})
    a1.step(rd.t_cmd, rd.xd[:, 0] * MM, where="post", label="$x_d$ (20 Hz setpoints)", color="0.5")
    a1.plot(rd.t_plan, rd.xp[:, 0] * MM, label="$x_p$ (planned, 100 Hz)", lw=1.5, color="k")
    a1.plot(rd.t, rd.x[:, 0] * MM, "--", label="$x$ (measured)", lw=1.2, color=RUN_COLOURS[0])
    _finish(a1, "position [mm]")
    if rd.vd.size:
        a2.plot(rd.t_cmd, rd.vd[:, 0], color="0.5", label=r"$\dot x_d$")
    a2.plot(rd.t_plan, rd.vp[:, 0], label=r"$\dot x_p$", lw=1.5, color="k")
    a2.plot(rd.t, rd.v[:, 0], "--", label=r"$\dot x$", lw=1.0, color=RUN_COLOURS[0])
    a2.step(rd.t_plan, rd.v_max[:, 0], where="post", color="r", lw=1, label=r"bounds $\dot x^+$, $\dot x^-$")
    a2.step(rd.t_plan, rd.v_min[:, 0], where="post", color="r", lw=1)
    vd = rd.vd[:, 0] if rd.vd.size else np.zeros(1)
    hi = max(np.max(rd.v_max[:, 0]), np.max(vd), np.max(rd.v[:, 0]))
    lo = min(np.min(rd.v_min[:, 0]), np.min(vd), np.min(rd.v[:, 0]))
    a2.set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))   # the bounds and every trace in view
    _finish(a2, "velocity [m/s]")
    e = tracking_error(rd)[:, 0] * MM
    a3.plot(rd.t, e, color=RUN_COLOURS[0], lw=1.0, label=f"RMS {np.sqrt(np.mean(e * e)):.3g} mm")
    a3.axhline(0.0, color="k", lw=0.5)
    _finish(a3, "$x - x_p$ [mm]")
    a3.set_xlabel("time [s]")
    fig.suptitle(title or "Case 1: constrained planning + C1 (cf. seed Fig. 5.3)")
    return _save(fig, stem, formats)


def fig_disturbance(runs: Sequence[tuple[str, RunData]], stem: Path, t_step: Optional[float] = None,
                    true_load: Optional[tuple[np.ndarray, np.ndarray]] = None, formats=DEFAULT_FORMATS,
                    title: str = "") -> list[Path]:
    """Fig. 5.4: position, x − x_p [mm], load estimate vs the true load ``(t, F_dn(t))``, chamber pressures."""
    fig, ax = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    rd0 = runs[0][1]
    ax[0].plot(rd0.t_plan, rd0.xp[:, 0] * MM, label="$x_p$", lw=1.2, color="k", zorder=4)
    order = list(enumerate(runs))[::-1]          # C1 (first) drawn last = on top
    for i, (label, rd) in order:
        st = _style(i, len(runs))
        lab = _label(label, rd)
        ax[0].plot(rd.t, rd.x[:, 0] * MM, label=f"$x$ {lab}", **st)
        ax[1].plot(rd.t, tracking_error(rd)[:, 0] * MM, label=lab, **st)
        if rd.load_force_estimate.size and np.any(np.isfinite(rd.load_force_estimate[:, 0])):
            est = "estimate" if i == 0 or rd.controller == "arc" else "fixed nominal (no adaptation)"
            ax[2].plot(rd.t_ctrl, rd.load_force_estimate[:, 0], label=f"$\\hat F_{{dn}}$ {lab}: {est}", **st)
        if rd.p_head.size:
            w = {k: v for k, v in st.items() if k != "color"}
            ax[3].plot(rd.t, rd.p_head[:, 0] * MPA, color=HEAD, label=f"head $P_1$ {lab}", **w)
            ax[3].plot(rd.t, rd.p_rod[:, 0] * MPA, color=ROD, label=f"rod $P_2$ {lab}", **w)
    if true_load is not None:
        ax[2].plot(true_load[0], true_load[1], color="k", lw=1.0, ls="-.", label="true load $F_{dn}(t)$", zorder=5)
    _mark_step(ax, t_step)
    _finish(ax[0], "position [mm]")
    _finish(ax[1], "$x - x_p$ [mm]")
    _finish(ax[2], "load force [N]")
    _finish(ax[3], "chamber pressure [MPa]")
    ax[3].set_xlabel("time [s]")
    fig.suptitle(title or "Case 2: force step, C1 (ARC) vs C2 (DRC) (cf. seed Fig. 5.4)")
    return _save(fig, stem, formats)


def _relative_ylim(ax, rel: float = 0.05):
    """Keep a y-axis at least ±``rel`` of its data's magnitude wide, so constant traces that differ by
    round-off are not stretched into apparent variations."""
    ys = [np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()]
    ys = [y[np.isfinite(y)] for y in ys if y.size]
    ys = [y for y in ys if y.size]
    if not ys:
        return
    lo, hi = min(float(y.min()) for y in ys), max(float(y.max()) for y in ys)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    need = rel * max(abs(lo), abs(hi))
    if half < need and need > 0:
        ax.set_ylim(mid - need, mid + need)


def fig_parameters(runs: Sequence[tuple[str, RunData]], stem: Path,
                   truth: Optional[tuple[np.ndarray, np.ndarray]] = None, t_step: Optional[float] = None,
                   formats=DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """θ̂ of every run (cylinder 0), one panel per parameter (θ1..θ7 of ehm.control.arc), with the true θ(t)
    ``(t, θ (N×6 or N×7))`` where known."""
    n_par = max([rd.parameter_estimates.shape[2] for _, rd in runs
                 if rd.parameter_names and rd.parameter_estimates.size] or [6])
    n_par = min(max(n_par, 6), len(THETA_SYMBOLS))
    fig, axes = plt.subplots((n_par + 1) // 2, 2, figsize=(10, 2.9 * ((n_par + 1) // 2)), sharex=True)
    axes = axes.ravel()
    for ax in axes[n_par:]:
        ax.set_visible(False)
    for i, (label, rd) in list(enumerate(runs))[::-1]:
        if not rd.parameter_names or rd.parameter_estimates.size == 0:
            continue
        st = _style(i, len(runs))
        what = "" if rd.controller != "drc" else ": nominal (no adaptation)"
        for j in range(min(n_par, rd.parameter_estimates.shape[2])):
            axes[j].plot(rd.t_ctrl, rd.parameter_estimates[:, 0, j], label=f"$\\hat\\theta$ {_label(label, rd)}{what}",
                         **st)
    for j in range(n_par):
        if truth is not None and j < truth[1].shape[1]:
            axes[j].plot(truth[0], truth[1][:, j], color="k", lw=1.0, ls="-.", label="true", zorder=5)
        _finish(axes[j], f"$\\theta_{j + 1}$ = {THETA_SYMBOLS[j]} [{THETA_UNITS[j]}]", legend=(j == 0))
        axes[j].ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useOffset=False)
        _relative_ylim(axes[j])
    axes = axes[:n_par]
    _mark_step(axes, t_step)
    axes[-1].set_xlabel("time [s]")
    axes[-2].set_xlabel("time [s]")
    fig.suptitle(title or "Parameter estimates θ̂ against the plant's true θ (seed §4.1)")
    return _save(fig, stem, formats)


def fig_arm_cylinders(runs: Sequence[tuple[str, RunData]], stem: Path, formats=DEFAULT_FORMATS,
                      title: str = "") -> list[Path]:
    """Fig. 5.5: per cylinder (rows) x_d, x_p, x (left) and x − x_p [mm] (right) of every run."""
    rd0 = runs[0][1]
    fig, ax = plt.subplots(rd0.n, 2, figsize=(12, 2.9 * rd0.n), sharex=True, squeeze=False)
    for i, name in enumerate(rd0.names):
        ax[i, 0].step(rd0.t_cmd, rd0.xd[:, i] * MM, where="post", color="0.6", label="$x_d$ (20 Hz)")
        ax[i, 0].plot(rd0.t_plan, rd0.xp[:, i] * MM, color="k", lw=1.2, label="$x_p$ (100 Hz)")
        for r, (label, rd) in list(enumerate(runs))[::-1]:
            st = _style(r, len(runs))
            ax[i, 0].plot(rd.t, rd.x[:, i] * MM, label=f"$x$ {_label(label, rd)}", **st)
            ax[i, 1].plot(rd.t, tracking_error(rd)[:, i] * MM, label=_label(label, rd), **st)
        ax[i, 1].axhline(0.0, color="k", lw=0.5)
        _finish(ax[i, 0], f"{name} [mm]")
        _finish(ax[i, 1], f"{name}: $x - x_p$ [mm]")
    ax[-1, 0].set_xlabel("time [s]")
    ax[-1, 1].set_xlabel("time [s]")
    fig.suptitle(title or "Working arm: cylinder trajectories and tracking errors (cf. seed Fig. 5.5)")
    return _save(fig, stem, formats)


def _path_arrows(a, xy: np.ndarray, color, n: int = 8):
    """Arrows along a path (x, z in the first two columns) in its direction of travel (``n`` of them,
    evenly spaced by arc length)."""
    xy = np.asarray(xy)[:, :2]
    d = np.hypot(np.diff(xy[:, 0]), np.diff(xy[:, 1]))
    s = np.concatenate([[0.0], np.cumsum(d)])
    if s[-1] <= 0:
        return
    for target in np.linspace(0, s[-1], n + 2)[1:-1]:
        k = int(np.searchsorted(s, target))
        k2 = min(k + max(1, len(s) // 200), len(s) - 1)
        if k2 > k and d[k:k2].sum() > 0:
            a.annotate("", xy=tuple(xy[k2]), xytext=tuple(xy[k]),
                       arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.5, "mutation_scale": 22},
                       zorder=7)


def tool_path_error_series(rd: RunData) -> tuple[np.ndarray, np.ndarray]:
    """(t, |p − p_d|) [s, m] of the tool point over the commanded interval (p_d interpolated)."""
    if rd.pose_desired.shape[0] < 2 or rd.pose_measured.shape[0] < 2:
        return np.zeros(0), np.zeros(0)
    t = rd.t_pose
    sel = (t >= rd.t_cmd[0]) & (t <= rd.t_cmd[-1]) & np.all(np.isfinite(rd.pose_measured), axis=1)
    dx = rd.pose_measured[sel, 0] - np.interp(t[sel], rd.t_cmd, rd.pose_desired[:, 0])
    dz = rd.pose_measured[sel, 1] - np.interp(t[sel], rd.t_cmd, rd.pose_desired[:, 1])
    return t[sel], np.hypot(dx, dz)


def fig_tool_path(runs: Sequence[tuple[str, RunData]], stem: Path, formats=DEFAULT_FORMATS,
                  title: str = "") -> list[Path]:
    """Fig. 5.6: tool-point path of each run against the desired one (x–z plane), start and direction
    marked; below, the path error |p − p_d| [mm] over time."""
    fig = plt.figure(figsize=(8, 10))
    a = fig.add_axes([0.12, 0.36, 0.8, 0.58])
    b = fig.add_axes([0.12, 0.06, 0.8, 0.22])
    rd0 = runs[0][1]
    des = rd0.pose_desired[np.all(np.isfinite(rd0.pose_desired), axis=1)]
    a.plot(des[:, 0], des[:, 1], "k-", lw=2.2, label="desired", zorder=1)
    if des.shape[0]:
        a.plot(des[0, 0], des[0, 1], "ko", ms=9, mfc="none", mew=2, label="start", zorder=6)
        _path_arrows(a, des, "k")
    for i, (label, rd) in list(enumerate(runs))[::-1]:
        st = _style(i, len(runs))
        pm = rd.pose_measured[np.all(np.isfinite(rd.pose_measured), axis=1)]
        a.plot(pm[:, 0], pm[:, 1], label=_label(label, rd), **st)
        if pm.shape[0]:
            a.plot(pm[-1, 0], pm[-1, 1], "s", color=st["color"], ms=6, label=f"end {label}", zorder=6)
        te, err = tool_path_error_series(rd)
        b.plot(te, err * MM, label=_label(label, rd), **st)
    a.set_xlabel("x [m] (forward)")
    a.set_ylabel("z [m] (up)")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    a.legend(loc="best", fontsize=8)
    _finish(b, "$|p - p_d|$ [mm]")
    b.set_xlabel("time [s]")
    fig.suptitle(title or "Tool-point path (cf. seed Fig. 5.6); arrows: direction of travel")
    return _save(fig, stem, formats, tight=False)


# --- actuation and generic figures -----------------------------------------------------------------------
def fig_actuation(rd: RunData, stem: Path, command_limit: Optional[np.ndarray] = None, formats=DEFAULT_FORMATS,
                  title: str = "") -> list[Path]:
    """Valve commands (limit dashed, saturated ticks in red), head/rod pressures, the LS circuit's pump
    flow and pressures, the tipping moment — each where the run recorded it."""
    flow = rd.command_mode == "flow"
    velocity = rd.command_mode == "velocity"   # downstream-compensated sections: actuator velocity [m/s]
    scale, unit = (LPM, "L/min") if flow else ((1.0e3, "mm/s") if velocity else (1.0, "-"))
    if velocity:
        command_limit = None   # the controllers' limits are flows (±flow_limit/A depends on the direction)
    ls_circuit = rd.load_sensing_pressure.size and np.any(rd.load_sensing_pressure != 0)
    tipping = rd.tipping_moment.size and np.any(rd.tipping_moment != 0)
    rows = [("command", 1.0)] + [("pressure", 1.0)] * bool(rd.p_head.size) + \
        [("pump", 0.9)] * bool(ls_circuit) + [("tipping", 0.6)] * bool(tipping)
    fig, ax = plt.subplots(len(rows), 1, figsize=(9, 2.6 * len(rows) + 0.6), sharex=True, squeeze=False,
                           gridspec_kw={"height_ratios": [h for _, h in rows]})
    ax = ax[:, 0]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    k = 0
    for i, name in enumerate(rd.names):
        c = colours[i % len(colours)]
        if rd.command.size:
            ax[k].plot(rd.t_ctrl, rd.command[:, i] * scale, color=c, lw=1.0, label=name)
            if rd.saturated.size and np.any(rd.saturated[:, i]):
                sat = rd.saturated[:, i]
                ax[k].plot(rd.t_ctrl[sat], rd.command[sat, i] * scale, "o", color="r", ms=2.5,
                           label=f"{name} saturated ({np.count_nonzero(sat)} ticks)")
    if command_limit is not None:
        lims = np.asarray(command_limit, dtype=float)
        same = np.all(lims == lims[0])
        for i, lim in enumerate(lims[:1] if same else lims):
            if np.isfinite(lim):
                c = "k" if same else colours[i % len(colours)]
                who = "" if same else f"{rd.names[i]} "
                for sgn in (1, -1):
                    ax[k].axhline(sgn * lim * scale, color=c, lw=0.8, ls="--",
                                  label=f"{who}limit ±{lim * scale:.3g}{'' if unit == '-' else ' ' + unit}"
                                  if sgn > 0 else None)
    _finish(ax[k], ("valve command: flow" if flow else "valve command: velocity" if velocity else
                    "valve command: spool" if rd.command_mode else "valve command")
            + f" [{unit}]")
    k += 1
    if rd.p_head.size:
        for i, name in enumerate(rd.names):
            tag = f" {name}" if rd.n > 1 else ""
            ls = ("-", "--", ":", "-.")[i % 4]
            ax[k].plot(rd.t, rd.p_head[:, i] * MPA, color=HEAD, ls=ls, lw=1.0, label=f"head{tag}")
            ax[k].plot(rd.t, rd.p_rod[:, i] * MPA, color=ROD, ls=ls, lw=1.0, label=f"rod{tag}")
        if rd.supply_pressure.size and not ls_circuit:
            ax[k].plot(rd.t, rd.supply_pressure * MPA, color="0.4", lw=0.8, label="supply")
        _finish(ax[k], "chamber pressure [MPa]")
        k += 1
    if ls_circuit:
        ax[k].plot(rd.t, rd.pump_flow * LPM, color="tab:green", lw=1.0, label="pump flow")
        _finish(ax[k], "pump flow [L/min]")
        tw = ax[k].twinx()
        tw.plot(rd.t, rd.supply_pressure * MPA, color="tab:purple", lw=1.0, label="pump pressure")
        tw.plot(rd.t, rd.load_sensing_pressure * MPA, color="tab:brown", lw=1.0, ls="--", label="LS pressure")
        tw.set_ylabel("pressure [MPa]")
        h1, l1 = ax[k].get_legend_handles_labels()
        h2, l2 = tw.get_legend_handles_labels()
        ax[k].legend(h1 + h2, l1 + l2, loc="best", fontsize=8)
        k += 1
    if tipping:
        ax[k].plot(rd.t, rd.tipping_moment / 1e3, color="tab:red", lw=1.0, label="tipping moment")
        ax[k].axhline(0.0, color="k", lw=0.8)
        _finish(ax[k], "tipping moment [kN·m]\n(< 0: stable)")
        k += 1
    ax[-1].set_xlabel("time [s]")
    fig.suptitle(title or f"Actuation ({rd.controller})")
    return _save(fig, stem, formats)


def fig_overview(rd: RunData, stem: Path, formats=DEFAULT_FORMATS, title: str = "") -> list[Path]:
    """Generic figure of any run: positions x_p, x and tracking errors x − x_p [mm] of every cylinder."""
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    e = tracking_error(rd)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, name in enumerate(rd.names):
        c = colours[i % len(colours)]
        if rd.t_plan.size:
            ax[0].plot(rd.t_plan, rd.xp[:, i] * MM, lw=1.2, color=c, label=f"$x_p$ {name}")
        ax[0].plot(rd.t, rd.x[:, i] * MM, "--", lw=1.0, color=c, label=f"$x$ {name}")
        ax[1].plot(rd.t, e[:, i] * MM, color=c, lw=1.0, label=name)
    _finish(ax[0], "position [mm]")
    _finish(ax[1], "$x - x_p$ [mm]")
    ax[1].set_xlabel("time [s]")
    fig.suptitle(title or f"run ({rd.controller})")
    return _save(fig, stem, formats)
