"""Figures reproducing the seed paper's Figs. 5.3–5.6 from RunData (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ehm.analysis.metrics import tracking_error  # noqa: E402
from ehm.rundata import RunData  # noqa: E402

MM = 1e3


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_constrained(rd: RunData, path: Path) -> Path:
    """Fig. 5.3: positions x_d, x_p, x and velocities ẋ_d, ẋ_p, ẋ with the velocity bounds (cylinder 0)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.step(rd.t_cmd, rd.xd[:, 0] * MM, where="post", label="$x_d$ (20 Hz setpoints)", color="0.5")
    a1.plot(rd.t_plan, rd.xp[:, 0] * MM, label="$x_p$ (planned, 100 Hz)", lw=1.5)
    a1.plot(rd.t, rd.x[:, 0] * MM, "--", label="$x$ (measured)", lw=1.2)
    a1.set_ylabel("position [mm]")
    a1.legend(loc="best")
    a1.grid(alpha=0.3)
    a2.plot(rd.t_cmd, rd.vd[:, 0], color="0.5", label=r"$\dot x_d$")
    a2.plot(rd.t_plan, rd.vp[:, 0], label=r"$\dot x_p$", lw=1.5)
    a2.plot(rd.t, rd.v[:, 0], "--", label=r"$\dot x$", lw=1.0)
    a2.step(rd.t_plan, rd.v_max[:, 0], where="post", color="r", lw=1, label=r"$\dot x^+$, $\dot x^-$")
    a2.step(rd.t_plan, rd.v_min[:, 0], where="post", color="r", lw=1)
    lo = min(np.min(rd.v_min[:, 0]), np.min(rd.v[:, 0]))
    hi = max(np.max(rd.v_max[:, 0]), np.max(rd.vd[:, 0]), np.max(rd.v[:, 0]))
    a2.set_ylim(max(lo, -2 * hi) * 1.1 if lo < 0 else -0.05, hi * 1.2)
    a2.set_ylabel("velocity [m/s]")
    a2.set_xlabel("time [s]")
    a2.legend(loc="best", ncol=2)
    a2.grid(alpha=0.3)
    fig.suptitle("Case 1: constrained planning + C1 (cf. seed Fig. 5.3)")
    return _save(fig, path)


def fig_disturbance(runs: Sequence[tuple[str, RunData]], path: Path, t_step: float | None = None) -> Path:
    """Fig. 5.4: position, tracking errors of C1 vs C2, load-force estimate, chamber pressures."""
    fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    label0, rd0 = runs[0]
    ax[0].plot(rd0.t_plan, rd0.xp[:, 0] * MM, label="$x_p$", lw=1.5, color="k")
    for label, rd in runs:
        ax[0].plot(rd.t, rd.x[:, 0] * MM, "--", label=f"$x$ {label}")
        ax[1].plot(rd.t, tracking_error(rd)[:, 0] * MM, label=f"{label} ({rd.controller})")
        if rd.load_force_estimate.size:
            ax[2].plot(rd.t_ctrl, rd.load_force_estimate[:, 0], label=f"{label} estimate")
        ax[3].plot(rd.t, rd.p_head[:, 0] / 1e6, label=f"$P_1$ {label}")
        ax[3].plot(rd.t, rd.p_rod[:, 0] / 1e6, ":", label=f"$P_2$ {label}")
    if t_step is not None:
        for a in ax:
            a.axvline(t_step, color="r", lw=0.8, alpha=0.6)
    ax[0].set_ylabel("position [mm]")
    ax[1].set_ylabel("$x - x_p$ [mm]")
    ax[2].set_ylabel("load force $\\hat F_{dn}$ [N]")
    ax[3].set_ylabel("pressure [MPa]")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.suptitle("Case 2: 1 kN disturbance, C1 (ARC) vs C2 (DRC) (cf. seed Fig. 5.4)")
    return _save(fig, path)


def fig_arm_cylinders(runs: Sequence[tuple[str, RunData]], path: Path) -> Path:
    """Fig. 5.5: per cylinder x_d (20 Hz), x_p (100 Hz) and x of each run."""
    rd0 = runs[0][1]
    fig, ax = plt.subplots(rd0.n, 1, figsize=(8, 2.8 * rd0.n), sharex=True)
    ax = np.atleast_1d(ax)
    for i, name in enumerate(rd0.names):
        ax[i].step(rd0.t_cmd, rd0.xd[:, i] * MM, where="post", color="0.6", label="$x_d$ (20 Hz)")
        ax[i].plot(rd0.t_plan, rd0.xp[:, i] * MM, color="k", lw=1.2, label="$x_p$ (100 Hz)")
        for label, rd in runs:
            ax[i].plot(rd.t, rd.x[:, i] * MM, "--", lw=1.2, label=f"$x$ {label} ({rd.controller})")
        ax[i].set_ylabel(f"{name} [mm]")
        ax[i].grid(alpha=0.3)
        ax[i].legend(loc="best", fontsize=8)
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("Working arm: cylinder trajectories (cf. seed Fig. 5.5)")
    return _save(fig, path)


def fig_tool_path(runs: Sequence[tuple[str, RunData]], path: Path) -> Path:
    """Fig. 5.6: tool-point path of each run against the desired square (x–z plane)."""
    fig, a = plt.subplots(1, 1, figsize=(6.5, 6))
    rd0 = runs[0][1]
    a.plot(rd0.pose_desired[:, 0], rd0.pose_desired[:, 1], "k-", lw=2, label="desired")
    for label, rd in runs:
        a.plot(rd.pose_measured[:, 0], rd.pose_measured[:, 1], "--", lw=1.3, label=f"{label} ({rd.controller})")
    a.set_xlabel("x [m] (forward)")
    a.set_ylabel("z [m] (up)")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    a.legend(loc="best")
    fig.suptitle("Tool-point path (cf. seed Fig. 5.6)")
    return _save(fig, path)


def fig_overview(rd: RunData, path: Path, title: str = "") -> Path:
    """Generic figure of any run: positions and tracking errors of every cylinder."""
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    e = tracking_error(rd)
    for i, name in enumerate(rd.names):
        ax[0].plot(rd.t_plan, rd.xp[:, i] * MM, lw=1.2, label=f"$x_p$ {name}")
        ax[0].plot(rd.t, rd.x[:, i] * MM, "--", lw=1.0, label=f"$x$ {name}")
        ax[1].plot(rd.t, e[:, i] * MM, label=name)
    ax[0].set_ylabel("position [mm]")
    ax[1].set_ylabel("$x - x_p$ [mm]")
    ax[1].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.suptitle(title or f"run ({rd.controller})")
    return _save(fig, path)
