"""Hold-pose stability map of the working arm under a flow controller (issue 21, item 4). No ROS import.

At each hold pose — a grid over the cylinders' strokes, so every pose is reachable by construction and
the grid spans the whole reachable workspace — the arm plant of a scenario starts at rest, the controller
makes a small rest-to-rest move of ``move`` [m] per cylinder (C² smoothstep over ``move_time`` s, towards
the middle of each stroke) and then holds. A limit cycle shows as a persistent oscillation: the
**oscillation amplitude** is half the peak-to-peak of x − x̄ per cylinder over [``settle``, ``duration``]
(x̄ the mean there; with a decaying transient the band also catches its tail). A pose is stable when the
amplitude of every cylinder is below ``amplitude_limit`` (0.1 mm after 3 s of hold in the issue).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ehm.signals import Reference


@dataclass(frozen=True)
class HoldResult:
    """One hold pose: cylinder positions x0 [m], tool pose (x, z, pitch) [m, m, rad], amplitude per
    cylinder [m], the largest [m], stable flag, the largest |x − x_r| at the end [m]."""

    position: tuple[float, ...]
    pose: tuple[float, float, float]
    amplitude: tuple[float, ...]
    amplitude_max: float
    stable: bool
    final_error_max: float


def smoothstep(s: float) -> tuple[float, float]:
    """C² unit step p(s), p'(s) on s ∈ [0, 1] (quintic, zero velocity/acceleration at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def hold_grid(strokes: Sequence[float], per_axis: int = 5, margin: float = 0.05) -> list[tuple[float, ...]]:
    """Cylinder positions on a ``per_axis``^n grid over each stroke, ``margin`` (fraction) off the ends."""
    if per_axis < 2 or not 0.0 <= margin < 0.5:
        raise ValueError("per_axis must be >= 2 and margin in [0, 0.5)")
    axes = [np.linspace(margin * L, (1.0 - margin) * L, per_axis) for L in strokes]
    return [tuple(float(v) for v in p) for p in itertools.product(*axes)]


def run_hold(scenario_mapping: Mapping, position: Sequence[float], move: float = 0.01, move_time: float = 0.5,
             duration: float = 4.0, settle: float = 3.0, amplitude_limit: float = 1.0e-4) -> HoldResult:
    """Simulate one hold pose with the scenario's plant and controller (its planner/command unused).

    ``scenario_mapping``: an arm scenario (``plant.kind: arm``); its ``plant.initial_pose`` is replaced by
    ``position``. Returns a :class:`HoldResult`. Raises ConfigError/ValueError for a bad scenario.
    """
    from ehm.sim import build
    from ehm.sim.scenario import deep_merge, scenario_from_mapping

    m = deep_merge({k: v for k, v in scenario_mapping.items() if k != "variants"},
                   {"plant": {"initial_pose": [], "initial_position": [float(v) for v in position]}})
    sc = scenario_from_mapping(m)
    plant = build.build_plant(sc.plant)
    ctrl = build.build_controller(sc)
    kin = build.build_kinematics(sc.plant)
    strokes = build.strokes(plant)
    x0 = np.asarray(position, dtype=float)
    direction = np.where(x0 < 0.5 * strokes, 1.0, -1.0)
    dt = 1.0 / sc.rates.control
    n = int(round(duration / dt))
    meas = plant.measure()
    ctrl.reset(meas)
    tail = []
    for k in range(n):
        t = k * dt
        p, dp = smoothstep(t / move_time)
        xr = x0 + direction * move * p
        vr = direction * move * dp / move_time
        meas = plant.measure()
        out = ctrl.update(Reference(xr, vr, np.zeros_like(x0)), meas, dt)
        if t >= settle:
            tail.append(np.asarray(meas.position, dtype=float) - xr)
        plant.step(out.command, dt)
    e = np.array(tail)
    amp = 0.5 * (e.max(axis=0) - e.min(axis=0))
    pose = kin.forward(x0)
    return HoldResult(position=tuple(float(v) for v in x0), pose=(float(pose.x), float(pose.z), float(pose.pitch)),
                      amplitude=tuple(float(a) for a in amp), amplitude_max=float(np.max(amp)),
                      stable=bool(np.max(amp) < amplitude_limit), final_error_max=float(np.max(np.abs(e[-1]))))


def stability_map(scenario_mapping: Mapping, per_axis: int = 5, margin: float = 0.05, workers: int = 1,
                  **hold) -> list[HoldResult]:
    """:func:`run_hold` at every pose of :func:`hold_grid` over the scenario plant's strokes."""
    from ehm.sim import build
    from ehm.sim.scenario import scenario_from_mapping

    sc = scenario_from_mapping({k: v for k, v in scenario_mapping.items() if k != "variants"})
    strokes = build.strokes(build.build_plant(sc.plant))
    grid = hold_grid(strokes, per_axis, margin)
    if workers <= 1:
        return [run_hold(scenario_mapping, p, **hold) for p in grid]
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(int(workers)) as pool:
        return pool.starmap(_hold_star, [(dict(scenario_mapping), p, hold) for p in grid])


def _hold_star(mapping, position, hold) -> HoldResult:
    return run_hold(mapping, position, **hold)


def summary_lines(results: Sequence[HoldResult], amplitude_limit: float = 1.0e-4) -> list[str]:
    """Text summary: counts, the worst poses."""
    amps = np.array([r.amplitude_max for r in results])
    n_st = int(sum(r.stable for r in results))
    lines = [f"hold poses: {len(results)}, stable (amplitude < {amplitude_limit * 1e3:g} mm after the settle time): "
             f"{n_st}, limit cycles/unsettled: {len(results) - n_st}",
             f"amplitude [mm]: median {1e3 * np.median(amps):.4f}, max {1e3 * amps.max():.4f}",
             "worst poses (cylinder x [m] -> tool x, z [m], pitch [rad]: amplitude boom/arm/tilt [mm]):"]
    for r in sorted(results, key=lambda r: -r.amplitude_max)[:5]:
        lines.append(f"  {np.round(r.position, 3).tolist()} -> ({r.pose[0]:.2f}, {r.pose[1]:.2f}, {r.pose[2]:.2f}): "
                     + " / ".join(f"{1e3 * a:.4f}" for a in r.amplitude))
    return lines


def amplitude_ok(results: Sequence[HoldResult]) -> bool:
    """True if every pose is stable."""
    return all(r.stable for r in results)

