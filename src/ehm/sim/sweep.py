"""Property sweep of the offline closed loop over random scenarios (issue 8, item 5).

Each scenario is a shipped scenario mapping (``config/scenarios/case1_constrained.yaml`` for the
single-cylinder rig, ``arm_square.yaml`` for the working arm) with a random patch deep-merged onto it:

- the case: cylinder with ARC (C1), DRC (C2) or PID, or the arm with the lightweight controller or the
  open-loop feed-forward (C3);
- asymmetric planner bounds v_min < 0 < v_max, a_min < 0 < a_max (and, for the arm, a random pump-flow
  budget or none);
- the plant's "true" parameters (``plant.overrides``): moving mass, constant load, bulk modulus, friction,
  leakage each within ±``plant_variation``; for the arm the payload mass (written into a generated copy of
  the machine file, see :func:`arm_machine_file`) and the hydraulics' bulk modulus, friction and leakage;
- the controller's nominal model (``controller.overrides``) mismatched by up to ±``mismatch``;
- a random external force profile (steps, ramps, sines up to ``force_amplitude_max``; on the boom for the
  arm);
- random setpoints: rest-to-rest moves or a sine inside the stroke, or tool waypoints / a rectangle
  inside the workspace box (redrawn until the IK reaches the whole path);
- a short duration.

:func:`check_run` then checks the properties every run must have, whatever the parameters:

- ``bound_violations``: planned ẋ_p, ẍ_p inside the bounds in force (:func:`ehm.analysis.metrics.
  bound_violations`), must be 0;
- ``bounds_widened``: the bounds in force never wider than the configured planner bounds, must be 0;
- ``flow_budget_violations``: Σ A(direction)·|ẋ_p| ≤ pump_flow_max at every planner sample (arm with a
  budget), must be 0;
- ``pressure_low`` / ``pressure_high``: chamber pressures inside [cavitation_pressure, relief_pressure]
  of that plant, must be 0;
- ``non_finite``: number of NaN/inf entries in the run data (outside the fields that are NaN by
  design), must be 0;

plus tracking figures for the summary (RMS and max |x − x_p|). :func:`run_sweep` runs many scenarios in
parallel (multiprocessing, no ROS import anywhere).

Everything is deterministic from ``(seed, index)``: :func:`scenario_rng` seeds one generator per scenario.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import math
import multiprocessing as mp
import os
import tempfile
import time
import traceback
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np
import yaml

from ehm.config import ConfigError, from_mapping, load_yaml
from ehm.sim.scenario import Scenario, deep_merge, load_scenario_mapping, resolve_path, scenario_from_mapping

#: Gravitational acceleration [m/s²] (the constant load of the rig is −m·g·sin(incline)).
GRAVITY = 9.81

#: Case kinds: "<plant kind>/<controller kind>".
CASE_KINDS = ("cylinder/arc", "cylinder/drc", "cylinder/pid", "arm/lightweight", "arm/open_loop")

#: Controllers of each plant in a paired sweep (``SweepRanges.paired``): every scenario runs with each.
PAIRED_CONTROLLERS = {"cylinder": ("arc", "drc", "pid"), "arm": ("lightweight", "pid", "open_loop")}

#: Parameter file of the arm's flow-mode PID baseline.
ARM_PID_FILE = "config/control/pid_arm.yaml"

#: Base scenario file of each plant kind (its ``variants`` are dropped).
BASE_SCENARIOS = {"cylinder": "config/scenarios/case1_constrained.yaml", "arm": "config/scenarios/arm_square.yaml"}

#: Property counters of :func:`check_run` that must all be 0.
PROPERTY_KEYS = ("bound_violations", "bounds_widened", "flow_budget_violations", "pressure_low",
                 "pressure_high", "non_finite", "error")

#: Relative tolerance of the bounds-widened and flow-budget checks (round-off of the planner's arithmetic).
PLAN_RTOL = 1e-9

#: RunData fields that are NaN by design for some runs (checked only where they must be finite).
_NAN_BY_DESIGN = ("load_force_estimate", "pose_desired", "pose_measured")


@dataclass(frozen=True)
class SweepRanges:
    """Ranges of the random scenario draws (all uniform). SI units.

    duration: run length range [s]. mismatch: controller nominal-parameter mismatch, relative (0.3 = ±30 %).
    plant_variation: relative spread of the plant's true parameters around its machine file (0.3 = ±30 %).
    force_amplitude_max: largest |amplitude| of a force component [N]; force_components_max: up to this many.
    cylinder_velocity / cylinder_acceleration: range of |v_min|, v_max [m/s] and |a_min|, a_max [m/s²]
    of the rig's planner; arm_velocity / arm_acceleration: the same per arm cylinder.
    pump_flow: range of the arm planner's pump_flow_max [m³/s]; no_pump_budget_probability: chance of none.
    stroke_margin: setpoints keep this distance from the stroke ends [m]. peak_velocity: point-to-point
    peak velocity range [m/s] (may exceed the planner bound on purpose). sine_amplitude [m], sine_period [s].
    dwell: rest between moves [s]. t_start: start of the motion [s].
    arm_payload: payload mass range [kg] (rounded to whole kg). workspace_x, workspace_z [m], workspace_pitch
    [rad]: box of the tool waypoints. leg_time: time per task leg [s]. arm_waypoints: (min, max) count.
    max_redraws: attempts at a reachable task path before giving up (ValueError).
    paired: run every scenario with each controller of its plant (:data:`PAIRED_CONTROLLERS`) on the very same
    draw (plant, mismatch of the plant model, setpoints, forces) instead of one random controller.
    """

    duration: tuple[float, float] = (2.0, 4.0)
    mismatch: float = 0.3
    plant_variation: float = 0.3
    force_amplitude_max: float = 3000.0
    force_components_max: int = 2
    cylinder_velocity: tuple[float, float] = (0.05, 0.3)
    cylinder_acceleration: tuple[float, float] = (0.3, 3.0)
    arm_velocity: tuple[float, float] = (0.03, 0.15)
    arm_acceleration: tuple[float, float] = (0.2, 2.0)
    pump_flow: tuple[float, float] = (3.0e-4, 7.5e-4)
    no_pump_budget_probability: float = 0.3
    stroke_margin: float = 0.02
    peak_velocity: tuple[float, float] = (0.05, 0.4)
    sine_amplitude: tuple[float, float] = (0.02, 0.2)
    sine_period: tuple[float, float] = (1.0, 6.0)
    dwell: tuple[float, float] = (0.0, 0.5)
    t_start: tuple[float, float] = (0.0, 0.5)
    arm_payload: tuple[float, float] = (0.0, 150.0)
    workspace_x: tuple[float, float] = (0.8, 2.3)
    workspace_z: tuple[float, float] = (0.0, 1.2)
    workspace_pitch: tuple[float, float] = (0.0, 3.0)
    leg_time: tuple[float, float] = (0.5, 1.5)
    arm_waypoints: tuple[int, int] = (2, 4)
    max_redraws: int = 200
    paired: bool = False

    def validate(self) -> None:
        """Raise ValueError naming the field for an empty, reversed or out-of-range range."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                if len(v) != 2 or not v[0] <= v[1]:
                    raise ValueError(f"{f.name} must be a range (low, high) with low <= high, got {v}")
        for name in ("duration", "cylinder_velocity", "cylinder_acceleration", "arm_velocity",
                     "arm_acceleration", "pump_flow", "peak_velocity", "sine_amplitude", "sine_period",
                     "leg_time"):
            if not getattr(self, name)[0] > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("dwell", "t_start", "arm_payload"):
            if not getattr(self, name)[0] >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("mismatch", "plant_variation"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)}")
        if not 0.0 <= self.no_pump_budget_probability <= 1.0:
            raise ValueError("no_pump_budget_probability must be in [0, 1]")
        if self.force_amplitude_max < 0 or self.force_components_max < 0:
            raise ValueError("force_amplitude_max and force_components_max must be >= 0")
        if self.stroke_margin < 0:
            raise ValueError("stroke_margin must be >= 0 m")
        if self.arm_waypoints[0] < 2:
            raise ValueError(f"arm_waypoints needs at least 2, got {self.arm_waypoints}")
        if self.max_redraws < 1:
            raise ValueError("max_redraws must be >= 1")


def scenario_rng(seed: int, index: int) -> np.random.Generator:
    """The random generator of scenario ``index`` of the sweep with ``seed`` (independent streams)."""
    if int(seed) < 0 or int(index) < 0:
        raise ValueError(f"seed and index must be >= 0, got {seed}, {index}")
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


# ---------------------------------------------------------------------------------------------- helpers

def _u(rng: np.random.Generator, lo_hi: Sequence[float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def _scale(rng: np.random.Generator, value: float, rel: float) -> float:
    """``value`` times a factor uniform in [1 − rel, 1 + rel]."""
    return float(value) * float(rng.uniform(1.0 - rel, 1.0 + rel))


@functools.lru_cache(maxsize=None)
def _base_mapping(plant_kind: str) -> dict:
    m = load_scenario_mapping(BASE_SCENARIOS[plant_kind])
    return {k: v for k, v in m.items() if k not in ("variants", "description")}


@functools.lru_cache(maxsize=None)
def _yaml(path: str) -> dict:
    return load_yaml(resolve_path(path))


def _fresh(plant_kind: str) -> dict:
    return copy.deepcopy(_base_mapping(plant_kind))


@functools.lru_cache(maxsize=None)
def _arm_kinematics(machine: str):
    from ehm.sim.build import build_kinematics
    from ehm.sim.scenario import PlantConfig

    return build_kinematics(PlantConfig(kind="arm", machine=machine, initial_pose=(1.0, 1.0, 1.0)))


def arm_machine_file(payload_mass: float, base: str = "config/machine/wheel_loader_arm.yaml",
                     directory: Optional[str | Path] = None) -> str:
    """A copy of the arm machine file with ``inertia.payload_mass`` = ``payload_mass`` [kg].

    The arm's payload is not part of ``plant.overrides`` (those go onto the hydraulics), so the sweep writes
    a machine file per payload. The file name is derived from the content, the write is atomic, so parallel
    workers may call this concurrently. ``directory`` defaults to ``<tmp>/ehm_sweep_machines``.

    Returns
    -------
    str
        Absolute path of the machine file.

    Raises
    ------
    ValueError
        If ``payload_mass`` is negative or not finite.
    """
    if not (math.isfinite(payload_mass) and payload_mass >= 0.0):
        raise ValueError(f"payload_mass must be finite and >= 0 kg, got {payload_mass}")
    data = copy.deepcopy(_yaml(base))
    data["inertia"]["payload_mass"] = float(payload_mass)
    text = yaml.safe_dump(data, sort_keys=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    d = Path(directory) if directory is not None else Path(tempfile.gettempdir()) / "ehm_sweep_machines"
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"arm_payload_{payload_mass:g}kg_{digest}.yaml"
    if not path.exists():
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    return str(path)


def _force_profile(rng: np.random.Generator, r: SweepRanges, duration: float) -> list[dict]:
    comps = []
    for _ in range(int(rng.integers(0, r.force_components_max + 1))):
        kind = str(rng.choice(["step", "ramp", "sine"]))
        c = {"kind": kind, "amplitude": float(rng.uniform(-r.force_amplitude_max, r.force_amplitude_max)),
             "start_time": _u(rng, (0.0, duration))}
        if kind == "ramp":
            c["duration"] = _u(rng, (0.1, max(0.1, duration)))
        if kind == "sine":
            c["frequency"] = _u(rng, (0.2, 3.0))
            c["phase"] = _u(rng, (0.0, 2.0 * math.pi))
        if rng.random() < 0.3:
            c["end_time"] = c["start_time"] + _u(rng, (0.1, duration))
        comps.append(c)
    return comps


def _planner_bounds(rng: np.random.Generator, n: int, v: Sequence[float], a: Sequence[float]) -> dict:
    return {"v_min": [-_u(rng, v) for _ in range(n)], "v_max": [_u(rng, v) for _ in range(n)],
            "a_min": [-_u(rng, a) for _ in range(n)], "a_max": [_u(rng, a) for _ in range(n)]}


# ---------------------------------------------------------------------------------------- the rig (1-D)

#: The rig of the sweep: its data sheet, varied by ±plant_variation (the paper cases run the rig as built).
SWEEP_RIG = "config/machine/single_cylinder.yaml"


def _cylinder_scenario(rng: np.random.Generator, ctrl: str, r: SweepRanges, duration: float) -> dict:
    m = _fresh("cylinder")
    m["plant"]["machine"] = SWEEP_RIG
    plant = _yaml(m["plant"]["machine"])["plant"]
    stroke = float(plant["geometry"]["stroke"])
    lo, hi = r.stroke_margin, stroke - r.stroke_margin
    pv = r.plant_variation
    mass = _scale(rng, plant["mass"], pv)
    overrides = {
        "mass": mass,
        "constant_load": -GRAVITY * mass * float(rng.uniform(0.0, 1.0)),   # incline 0..90 deg
        "bulk_modulus": _scale(rng, plant["bulk_modulus"], pv),
        "viscous_friction": _scale(rng, plant["viscous_friction"], pv),
        "coulomb_friction": _scale(rng, plant["coulomb_friction"], pv),
        "leakage": _scale(rng, plant["leakage"], pv),
    }
    if rng.random() < 0.5:
        profile = {"kind": "point_to_point", "stroke": stroke, "t_start": _u(rng, r.t_start),
                   "positions": [_u(rng, (lo, hi)) for _ in range(int(rng.integers(2, 5)))],
                   "peak_velocity": _u(rng, r.peak_velocity), "dwell": _u(rng, r.dwell)}
        x0 = profile["positions"][0]
    else:
        amp = min(_u(rng, r.sine_amplitude), 0.5 * (hi - lo))
        profile = {"kind": "sine", "stroke": stroke, "t_start": _u(rng, r.t_start), "offset": _u(rng, (lo + amp, hi - amp)),
                   "amplitude": amp, "period": _u(rng, r.sine_period), "ramp_time": _u(rng, (0.2, 1.0))}
        x0 = profile["offset"]
    if rng.random() < 0.3:   # start away from x_d(0): the planner has to catch up at its bounds
        x0 = _u(rng, (lo, hi))
    m["plant"].update({"overrides": overrides, "force_profile": _force_profile(rng, r, duration),
                       "initial_position": [x0]})
    m["command"] = {"mode": "profile", "reference_hold": str(rng.choice(["zoh", "foh", "soh"])), "profile": profile}
    m["planner"] = _planner_bounds(rng, 1, r.cylinder_velocity, r.cylinder_acceleration)
    m["controller"] = {"kind": ctrl, "overrides": _cylinder_controller_mismatch(rng, ctrl, r.mismatch, stroke)}
    return m


def _cylinder_controller_mismatch(rng: np.random.Generator, ctrl: str, rel: float, stroke: float) -> dict:
    from ehm.sim.scenario import ControllerConfig

    base = ControllerConfig(kind=ctrl).params()
    c = base["cylinders"]["cylinder"]
    if ctrl == "pid":
        return {"cylinders": {"cylinder": {k: _scale(rng, c[k], rel)
                                           for k in ("feedforward_extend", "feedforward_retract")}}}
    # ARC/DRC: θ = [1/m, b_v/m, b_c/m, F_dn/m, βe, βe·Ci]; mismatch the physical quantities, then compose.
    th = [float(v) for v in c["theta_initial"]]
    m0 = 1.0 / th[0]
    bv, bc, fdn, beta, ci = th[1] * m0, th[2] * m0, th[3] * m0, th[4], th[5] / th[4]
    m_ = _scale(rng, m0, rel)
    bv, bc, fdn, beta, ci = (_scale(rng, v, rel) for v in (bv, bc, fdn, beta, ci))
    theta = [1.0 / m_, bv / m_, bc / m_, fdn / m_, beta, beta * ci, beta]   # θ7 = βe·k_v, k_v = 1 of its own kq
    lo, hi = c["theta_min"], c["theta_max"]
    theta = [float(min(max(t, a), b)) for t, a, b in zip(theta, lo, hi)]   # inside Ω_θ (a projection)
    patch = {"theta_initial": theta}
    for k in ("flow_gain_head", "flow_gain_rod"):
        patch[k] = _scale(rng, c[k], rel)
    # chamber volumes: mismatch the dead volumes, not the swept part (V02 = V_dead,rod + A2·stroke), else
    # the nominal rod chamber would vanish inside the stroke (a model no one would write down)
    swept = float(c["rod_area"]) * stroke
    patch["head_volume_at_zero"] = _scale(rng, c["head_volume_at_zero"], rel)
    patch["rod_volume_at_zero"] = _scale(rng, float(c["rod_volume_at_zero"]) - swept, rel) + swept
    return {"cylinders": {"cylinder": patch}}


# ------------------------------------------------------------------------------------------------- arm

def _arm_scenario(rng: np.random.Generator, ctrl: str, r: SweepRanges, duration: float) -> dict:
    m = _fresh("arm")
    hyd = _yaml(m["plant"]["hydraulics"])["hydraulics"]
    pv = r.plant_variation
    sections = []
    for s in hyd["sections"]:
        s = copy.deepcopy(s)
        for k in ("viscous_friction", "coulomb_friction", "leakage"):
            s[k] = _scale(rng, s[k], pv)
        sections.append(s)
    overrides = {"bulk_modulus": _scale(rng, hyd["bulk_modulus"], pv), "sections": sections}
    payload = float(round(_u(rng, r.arm_payload)))
    kin = _arm_kinematics(m["plant"]["machine"])
    task = _arm_task(rng, r, kin)
    m["plant"].update({"machine": arm_machine_file(payload, m["plant"]["machine"]), "overrides": overrides,
                       "force_profile": _force_profile(rng, r, duration), "initial_pose": task.pop("_initial_pose")})
    m["command"] = {"mode": "task", "reference_hold": str(rng.choice(["zoh", "foh", "soh"])), "task": task}
    m["planner"] = _planner_bounds(rng, 3, r.arm_velocity, r.arm_acceleration)
    m["planner"]["pump_flow_max"] = None if rng.random() < r.no_pump_budget_probability else _u(rng, r.pump_flow)
    from ehm.sim.scenario import ControllerConfig

    if ctrl == "pid":   # flow-mode PID of the arm: its feed-forwards are the areas, mismatched alike
        params_file = ARM_PID_FILE
        base = ControllerConfig(kind=ctrl, params_file=params_file).params()["cylinders"]
        keys = {"head_area": "feedforward_extend", "rod_area": "feedforward_retract"}
        m["controller"] = {"kind": ctrl, "params_file": params_file, "overrides": {"cylinders": {
            name: {keys[k]: _scale(rng, base[name][keys[k]], r.mismatch) for k in ("head_area", "rod_area")}
            for name in ("boom", "arm", "tilt")}}}
        return m
    base = ControllerConfig(kind=ctrl).params()["cylinders"]
    m["controller"] = {"kind": ctrl, "overrides": {"cylinders": {
        name: {k: _scale(rng, base[name][k], r.mismatch) for k in ("head_area", "rod_area")}
        for name in ("boom", "arm", "tilt")}}}
    return m


def _arm_task(rng: np.random.Generator, r: SweepRanges, kin) -> dict:
    """A reachable task path (waypoints or a rectangle) and its first pose as ``_initial_pose``."""
    from ehm.command.task_path import TaskPathParams, TaskPathSource

    for _ in range(r.max_redraws):
        interp = str(rng.choice(["linear", "smooth"]))
        pitch = _u(rng, r.workspace_pitch)
        if rng.random() < 0.3:
            cx, cz = _u(rng, r.workspace_x), _u(rng, r.workspace_z)
            sx = float(rng.choice([-1.0, 1.0])) * _u(rng, (0.1, 0.4))
            sz = float(rng.choice([-1.0, 1.0])) * _u(rng, (0.1, 0.4))
            task = {"interpolation": interp, "square": {"corner_x": cx, "corner_z": cz, "side_x": sx, "side_z": sz,
                                                        "pitch": pitch, "leg_time": _u(rng, r.leg_time),
                                                        "t_start": _u(rng, r.t_start)}}
            first = [cx, cz, pitch]
        else:
            n = int(rng.integers(r.arm_waypoints[0], r.arm_waypoints[1] + 1))
            t = _u(rng, r.t_start)
            wps = []
            for i in range(n):
                if i:
                    t += _u(rng, r.leg_time)
                wps.append([t, _u(rng, r.workspace_x), _u(rng, r.workspace_z), _u(rng, r.workspace_pitch)])
            task = {"interpolation": interp, "waypoints": wps}
            first = wps[0][1:]
        try:
            TaskPathSource(from_mapping(TaskPathParams, task, "task"), kin)
        except ConfigError:
            continue
        task["_initial_pose"] = [float(v) for v in first]
        return task
    raise ValueError(f"no reachable task path in {r.max_redraws} draws: widen or move the workspace box")


# ------------------------------------------------------------------------------------------- public API

def random_scenario(rng: np.random.Generator, index: int, ranges: Optional[SweepRanges] = None,
                    kind: Optional[str] = None) -> dict:
    """Draw one random scenario mapping (validated with :func:`ehm.sim.scenario.scenario_from_mapping`).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (use :func:`scenario_rng` for the sweep's per-index stream).
    index : int
        Scenario number; names the scenario ``sweep_<index>`` and seeds the plant's sensor RNG.
    ranges : SweepRanges, optional
        Ranges of the draws (default :class:`SweepRanges`).
    kind : str, optional
        Force a case from :data:`CASE_KINDS` or a paired one ("arm/pid") (default: drawn uniformly from
        :data:`CASE_KINDS`).

    Returns
    -------
    dict
        Scenario mapping, plus the bookkeeping key ``sweep`` = {"index", "kind"} (dropped by
        :func:`scenario_of`, which validates it).

    Raises
    ------
    ValueError
        Unknown ``kind``; no reachable arm path within ``ranges.max_redraws``.
    """
    r = ranges or SweepRanges()
    r.validate()
    if kind is None:
        kind = str(CASE_KINDS[int(rng.integers(0, len(CASE_KINDS)))])
    allowed = set(CASE_KINDS) | {f"{p}/{c}" for p, cs in PAIRED_CONTROLLERS.items() for c in cs}
    if kind not in allowed:
        raise ValueError(f"kind must be one of {sorted(allowed)}, got {kind!r}")
    plant_kind, ctrl = kind.split("/")
    duration = _u(rng, r.duration)
    m = (_cylinder_scenario if plant_kind == "cylinder" else _arm_scenario)(rng, ctrl, r, duration)
    m["name"] = f"sweep_{int(index)}"
    m["duration"] = duration
    m["plant"]["seed"] = int(index)
    scenario_of(m)   # validate now: a bad draw is a bug of this module, not a property failure
    m["sweep"] = {"index": int(index), "kind": kind}
    return m


def scenario_of(mapping: Mapping[str, Any]) -> Scenario:
    """The validated :class:`Scenario` of a sweep mapping (its ``sweep`` bookkeeping key removed)."""
    return scenario_from_mapping({k: v for k, v in mapping.items() if k != "sweep"})


def pressure_bounds(scenario: Scenario) -> tuple[float, float]:
    """(cavitation_pressure, relief_pressure) [Pa] of the scenario's plant (its true parameters)."""
    from ehm.sim import build

    if scenario.plant.kind == "cylinder":
        from ehm.plant import CylinderPlantParams

        pl = from_mapping(CylinderPlantParams, build.plant_mapping(scenario.plant), "plant").pressure_limits
    else:
        from ehm.plant.load_sensing import LoadSensingParams

        data = load_yaml(resolve_path(scenario.plant.hydraulics))
        pl = from_mapping(LoadSensingParams, deep_merge(data.get("hydraulics", data), scenario.plant.overrides),
                          "plant.hydraulics").pressure_limits
    return float(pl.cavitation_pressure), float(pl.relief_pressure)


def _flow_demand(vp: np.ndarray, head: np.ndarray, rod: np.ndarray) -> np.ndarray:
    """Σ_i A_head,i·max(ẋ_i, 0) + A_rod,i·max(−ẋ_i, 0) [m³/s] per planner sample."""
    return np.sum(head * np.maximum(vp, 0.0) + rod * np.maximum(-vp, 0.0), axis=1)


def check_run(rd, scenario: Scenario | Mapping[str, Any]) -> dict:
    """The sweep's properties and tracking figures of one run.

    Parameters
    ----------
    rd : ehm.rundata.RunData
        The run (from :func:`ehm.sim.loop.run_scenario`).
    scenario : Scenario or mapping
        The scenario it ran (a mapping is validated with :func:`scenario_of`).

    Returns
    -------
    dict
        Property counters (each must be 0): ``bound_violations`` (ẋ_p/ẍ_p outside the bounds in force),
        ``bounds_widened`` (bounds in force wider than the configured ones), ``flow_budget_violations``
        (planned pump flow above pump_flow_max), ``pressure_low`` / ``pressure_high`` (chamber pressure
        samples below the cavitation floor / above relief), ``non_finite`` (NaN/inf entries); and figures:
        ``pressure_min``, ``pressure_max``, ``cavitation_pressure``, ``relief_pressure`` [Pa],
        ``rms_error`` / ``max_error`` (per cylinder, RMS and max |x − x_p| [m]), ``rms_error_max`` /
        ``max_error_max`` (worst cylinder) [m], ``saturated_fraction`` [-], ``ok`` (all counters 0).

    Raises
    ------
    ValueError
        If the run data's cylinders do not match the scenario's.
    """
    from ehm.analysis.metrics import bound_violations, tracking_error
    from ehm.sim import build

    sc = scenario if isinstance(scenario, Scenario) else scenario_of(scenario)
    if tuple(rd.names) != tuple(sc.names):
        raise ValueError(f"run data cylinders {tuple(rd.names)} do not match the scenario's {sc.names}")
    out: dict[str, Any] = {}
    # non-finite entries (NaN-by-design fields only where they must be finite)
    bad = 0
    for f in fields(rd):
        a = getattr(rd, f.name)
        if not isinstance(a, np.ndarray) or a.dtype.kind not in "fc" or f.name in _NAN_BY_DESIGN:
            continue
        bad += int(np.count_nonzero(~np.isfinite(a)))
    if sc.controller.kind in ("arc", "drc"):
        bad += int(np.count_nonzero(~np.isfinite(rd.load_force_estimate)))
    if sc.plant.kind == "arm":
        bad += int(np.count_nonzero(~np.isfinite(rd.pose_desired)) + np.count_nonzero(~np.isfinite(rd.pose_measured)))
    out["non_finite"] = bad
    # planner
    out["bound_violations"] = bound_violations(rd)
    p = sc.planner
    cfg = {k: np.asarray(getattr(p, k), dtype=float) for k in ("v_min", "v_max", "a_min", "a_max")}
    tol = lambda b: PLAN_RTOL * np.maximum(np.abs(b), 1.0)  # noqa: E731
    out["bounds_widened"] = int(
        np.count_nonzero(rd.v_max > cfg["v_max"] + tol(cfg["v_max"])) +
        np.count_nonzero(rd.v_min < cfg["v_min"] - tol(cfg["v_min"])) +
        np.count_nonzero(rd.a_max > cfg["a_max"] + tol(cfg["a_max"])) +
        np.count_nonzero(rd.a_min < cfg["a_min"] - tol(cfg["a_min"])))
    out["flow_budget_violations"] = 0
    if p.pump_flow_max is not None and rd.vp.size:
        head, rod = build.cylinder_areas(build.build_plant(sc.plant))
        q = _flow_demand(rd.vp, head, rod)
        out["flow_budget_violations"] = int(np.count_nonzero(q > p.pump_flow_max * (1.0 + PLAN_RTOL)))
        out["planned_flow_max"] = float(np.max(q))
    # pressures (chamber states as measured; the sweep draws no pressure noise)
    lo, hi = pressure_bounds(sc)
    pr = np.concatenate([rd.p_head.ravel(), rd.p_rod.ravel()])
    fin = pr[np.isfinite(pr)]
    out["cavitation_pressure"], out["relief_pressure"] = lo, hi
    out["pressure_low"] = int(np.count_nonzero(fin < lo))
    out["pressure_high"] = int(np.count_nonzero(fin > hi))
    out["pressure_min"] = float(np.min(fin)) if fin.size else math.nan
    out["pressure_max"] = float(np.max(fin)) if fin.size else math.nan
    # tracking
    e = tracking_error(rd)
    rms = [float(np.sqrt(np.nanmean(e[:, i] ** 2))) for i in range(rd.n)]
    mx = [float(np.nanmax(np.abs(e[:, i]))) for i in range(rd.n)]
    out["rms_error"] = dict(zip(rd.names, rms))
    out["max_error"] = dict(zip(rd.names, mx))
    out["rms_error_max"] = max(rms)
    out["max_error_max"] = max(mx)
    out["saturated_fraction"] = float(np.mean(rd.saturated)) if rd.saturated.size else 0.0
    out["error"] = 0
    out["ok"] = all(out[k] == 0 for k in PROPERTY_KEYS)
    return out


def run_one(seed: int, index: int, ranges: Optional[SweepRanges] = None) -> dict:
    """Draw scenario ``index`` of sweep ``seed``, run it offline and check it.

    Never raises for a failing run: an exception inside the loop is reported as ``error`` = 1 with its
    traceback in ``traceback``. The result holds ``seed``, ``index``, ``kind``, ``duration`` [s],
    ``wall_time`` [s], the :func:`check_run` fields, and (only when a property failed) the ``mapping``.
    """
    from ehm.sim.loop import run_scenario

    if ranges is not None and ranges.paired:
        return run_paired(seed, index, ranges)
    mapping = random_scenario(scenario_rng(seed, index), index, ranges)
    res: dict[str, Any] = {"seed": int(seed), "index": int(index), "kind": mapping["sweep"]["kind"],
                           "duration": float(mapping["duration"])}
    t0 = time.perf_counter()
    try:
        sc = scenario_of(mapping)
        with np.errstate(all="ignore"):
            rd = run_scenario(sc)
        res.update(check_run(rd, sc))
    except Exception as exc:  # noqa: BLE001 - a crash of the loop is a property failure, reported
        res.update({k: 0 for k in PROPERTY_KEYS})
        res.update({"error": 1, "ok": False, "exception": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc()})
    res["wall_time"] = time.perf_counter() - t0
    if not res["ok"]:
        res["mapping"] = mapping
    return res


def _run_one_star(args) -> dict:
    return run_one(*args)


def run_sweep(n: int, seed: int = 0, workers: int = 1, progress: Optional[Callable[[int, int, dict], None]] = None,
              ranges: Optional[SweepRanges] = None, start_method: str = "spawn", chunksize: int = 4,
              start: int = 0) -> list[dict]:
    """Run scenarios ``start .. start+n-1`` of sweep ``seed`` and return their results sorted by index.

    Parameters
    ----------
    n : int
        Number of scenarios (>= 1).
    seed : int
        Sweep seed (>= 0); scenario i is :func:`random_scenario` of :func:`scenario_rng` (seed, i).
    workers : int
        Worker processes (1: run in this process, no pool).
    progress : callable(done, total, result), optional
        Called in the parent after every finished scenario (in completion order).
    ranges : SweepRanges, optional
    start_method : {"spawn", "fork", "forkserver"}
        multiprocessing start method of the pool.
    chunksize : int
        Scenarios per task sent to a worker (``Pool.imap_unordered``).
    start : int
        First scenario index.

    Returns
    -------
    list of dict
        :func:`run_one` results, ordered by index (independent of ``workers``).

    Raises
    ------
    ValueError
        For n < 1, workers < 1, chunksize < 1, negative seed/start.
    """
    if int(n) < 1 or int(workers) < 1 or int(chunksize) < 1:
        raise ValueError(f"n, workers and chunksize must be >= 1, got {n}, {workers}, {chunksize}")
    if int(seed) < 0 or int(start) < 0:
        raise ValueError(f"seed and start must be >= 0, got {seed}, {start}")
    r = ranges or SweepRanges()
    r.validate()
    tasks = [(int(seed), i, r) for i in range(int(start), int(start) + int(n))]
    results = []
    if workers == 1:
        it = map(_run_one_star, tasks)
        pool = None
    else:
        pool = mp.get_context(start_method).Pool(int(workers))
        it = pool.imap_unordered(_run_one_star, tasks, chunksize=int(chunksize))
    try:
        for res in it:
            results.append(res)
            if progress is not None:
                progress(len(results), len(tasks), res)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return sorted(results, key=lambda d: d["index"])


def failure_counts(results: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Per property of :data:`PROPERTY_KEYS`: number of scenarios where it failed (counter > 0)."""
    return {k: int(sum(1 for r in results if r.get(k, 0) > 0)) for k in PROPERTY_KEYS}


def summarise(results: Sequence[Mapping[str, Any]]) -> dict:
    """Summary of a sweep: failure counts, and per case kind the count and the distributions
    (min, median, 95th percentile, max) of the worst-cylinder RMS and max |x − x_p| [m] and of the
    pressure extremes relative to relief [-]."""
    out = {"n": len(results), "failed": int(sum(1 for r in results if not r["ok"])),
           "failures": failure_counts(results), "failed_indices": [r["index"] for r in results if not r["ok"]],
           "per_kind": {}}
    paired = paired_summary(results)
    if paired:
        out["paired"] = paired
    results = flatten(results)
    for kind in list(CASE_KINDS) + sorted({r["kind"] for r in results} - set(CASE_KINDS)):
        rk = [r for r in results if r["kind"] == kind]
        rs = [r for r in rk if "rms_error_max" in r]
        if not rk:
            continue
        d = {"n": len(rk), "failed": int(sum(1 for r in rk if not r["ok"]))}
        if not rs:
            out["per_kind"][kind] = d
            continue
        for key, vals in (("rms_error", [r["rms_error_max"] for r in rs]),
                          ("max_error", [r["max_error_max"] for r in rs]),
                          ("pressure_min_rel", [r["pressure_min"] / r["relief_pressure"] for r in rs]),
                          ("pressure_max_rel", [r["pressure_max"] / r["relief_pressure"] for r in rs])):
            v = np.asarray(vals, dtype=float)
            d[key] = {"min": float(np.min(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                      "max": float(np.max(v))}
        out["per_kind"][kind] = d
    return out


# ---------------------------------------------------------------------------------------- paired sweep

def paired_scenarios(seed: int, index: int, ranges: Optional[SweepRanges] = None) -> dict[str, dict]:
    """{controller kind: scenario mapping} of paired scenario ``index``: the plant kind is drawn from its own
    stream, then each controller of :data:`PAIRED_CONTROLLERS` gets :func:`random_scenario` from a *fresh*
    copy of the scenario's stream, so every draw up to the controller's own nominal model is identical
    (ARC and DRC even share that model: the same draws)."""
    plant = ("cylinder", "arm")[int(np.random.default_rng(np.random.SeedSequence([int(seed), int(index), 1]))
                                   .integers(0, 2))]
    return {c: random_scenario(scenario_rng(seed, index), index, ranges, kind=f"{plant}/{c}")
            for c in PAIRED_CONTROLLERS[plant]}


def run_paired(seed: int, index: int, ranges: Optional[SweepRanges] = None) -> dict:
    """Run paired scenario ``index`` with every controller of its plant.

    Returns one result like :func:`run_one`'s with ``kind`` = "<plant>/paired", the property counters summed
    over the controllers, ``ok`` if all are, and ``paired_results``: the per-controller results (each with
    its own ``kind`` "<plant>/<controller>")."""
    from ehm.sim.loop import run_scenario

    t0 = time.perf_counter()
    maps = paired_scenarios(seed, index, ranges)
    subs = []
    for ctrl, mapping in maps.items():
        res: dict[str, Any] = {"seed": int(seed), "index": int(index), "kind": mapping["sweep"]["kind"],
                               "duration": float(mapping["duration"])}
        t1 = time.perf_counter()
        try:
            sc = scenario_of(mapping)
            with np.errstate(all="ignore"):
                rd = run_scenario(sc)
            res.update(check_run(rd, sc))
        except Exception as exc:  # noqa: BLE001 - reported as a property failure
            res.update({k: 0 for k in PROPERTY_KEYS})
            res.update({"error": 1, "ok": False, "exception": f"{type(exc).__name__}: {exc}",
                        "traceback": traceback.format_exc()})
        res["wall_time"] = time.perf_counter() - t1
        if not res["ok"]:
            res["mapping"] = mapping
        subs.append(res)
    plant = subs[0]["kind"].split("/")[0]
    out: dict[str, Any] = {"seed": int(seed), "index": int(index), "kind": f"{plant}/paired",
                           "duration": float(sum(r["duration"] for r in subs)), "paired_results": subs}
    for k in PROPERTY_KEYS:
        out[k] = int(sum(r.get(k, 0) for r in subs))
    out["ok"] = all(r["ok"] for r in subs)
    out["wall_time"] = time.perf_counter() - t0
    return out


def flatten(results: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Results with every paired result replaced by its per-controller results."""
    out = []
    for r in results:
        out.extend(r["paired_results"] if "paired_results" in r else [r])
    return out


def paired_summary(results: Sequence[Mapping[str, Any]]) -> dict:
    """Side-by-side comparison of a paired sweep, per plant: for each controller the count, median, p95 and
    max of the worst-cylinder RMS |x − x_p| [m] over the scenarios where every controller completed, and
    per pair of controllers the share of those scenarios where the first has the lower RMS."""
    out = {}
    for plant, ctrls in PAIRED_CONTROLLERS.items():
        rows = []
        for r in results:
            if r.get("kind") != f"{plant}/paired":
                continue
            by = {s["kind"].split("/")[1]: s for s in r["paired_results"]}
            if all(c in by and "rms_error_max" in by[c] for c in ctrls):
                rows.append([by[c]["rms_error_max"] for c in ctrls])
        if not rows:
            continue
        a = np.asarray(rows, dtype=float)
        d = {"n": len(rows), "controllers": {}}
        for j, c in enumerate(ctrls):
            v = a[:, j]
            d["controllers"][c] = {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                                   "max": float(np.max(v)), "mean": float(np.mean(v))}
        d["lower_rms_share"] = {f"{ci}<{cj}": float(np.mean(a[:, i] < a[:, j]))
                                for i, ci in enumerate(ctrls) for j, cj in enumerate(ctrls) if i < j}
        out[plant] = d
    return out
