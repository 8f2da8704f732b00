"""Build the core objects of a scenario (plant, kinematics, setpoint source, planner, controller).

Used by the offline loop and by the nodes alike, so both compose exactly the same objects.
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np

from ehm.config import ConfigError, from_mapping
from ehm.sim.scenario import PlantConfig, Scenario, deep_merge


@contextlib.contextmanager
def section(key: str):
    """Re-raise a ValueError of a core constructor as a ConfigError naming the scenario section."""
    try:
        yield
    except ConfigError as exc:
        if exc.key.startswith(key):
            raise
        raise ConfigError(f"{key}.{exc.key}" if exc.key else key, str(exc).split(": ", 1)[-1]) from exc
    except ValueError as exc:
        raise ConfigError(key, str(exc)) from exc


def plant_mapping(cfg: PlantConfig) -> dict:
    """The plant's 'true' parameter mapping: its machine file's ``plant`` section + overrides."""
    data = cfg.machine_mapping()
    return deep_merge(data.get("plant", data), cfg.overrides)


def build_force_profile(cfg: PlantConfig):
    from ehm.plant import ForceProfile

    return ForceProfile.from_mapping(list(cfg.force_profile)) if cfg.force_profile else None


def build_arm_dynamics(cfg: PlantConfig):
    from ehm.kinematics.geometry import arm_from_mapping
    from ehm.plant.arm_dynamics import WorkingArmDynamics

    return WorkingArmDynamics(arm_from_mapping(cfg.machine_mapping(), cfg.machine))


def command_takes_every_state(cfg: PlantConfig) -> bool:
    """Whether the command layer needs the measured state of every control tick: the arm's does (it
    publishes the measured tool pose at control rate; in lockstep its node reads them in batches); the
    rig's only at its own ticks."""
    return cfg.kind == "arm"


def controller_reads_pressures(controller) -> bool:
    """Whether a motion controller's law reads the chamber pressures (its node then needs /ehm/hydraulics);
    True where the controller does not say."""
    return bool(getattr(controller, "reads_pressures", True))


def build_kinematics(cfg: PlantConfig):
    """Arm kinematics for the command layer (None for the single-cylinder rig)."""
    if cfg.kind != "arm":
        return None
    from ehm.kinematics import ArmGeometry, ArmKinematics

    data = cfg.machine_mapping()
    if "geometry" not in data:
        raise ConfigError("geometry", f"missing section in {cfg.machine}")
    return ArmKinematics(from_mapping(ArmGeometry, data["geometry"], "geometry"))


def build_plant(cfg: PlantConfig):
    """The plant of a scenario, reset to its initial position."""
    fp = build_force_profile(cfg)
    if cfg.kind == "cylinder":
        from ehm.plant import CylinderPlantParams, ValveControlledCylinder

        plant = ValveControlledCylinder(from_mapping(CylinderPlantParams, plant_mapping(cfg), "plant"),
                                        force_profile=fp, seed=cfg.seed)
    else:
        from ehm.plant.arm_plant import WorkingArmPlant
        from ehm.plant.load_sensing import LoadSensingParams

        data = cfg.hydraulics_mapping()
        hyd = from_mapping(LoadSensingParams, deep_merge(data.get("hydraulics", data), cfg.overrides),
                           "plant.hydraulics")
        plant = WorkingArmPlant(hyd, build_arm_dynamics(cfg), force_profile=fp, seed=cfg.seed)
    x0 = initial_position(cfg)
    if x0.size != len(plant.names):
        raise ValueError(f"plant.initial_position needs {len(plant.names)} entries, got {x0.size}")
    plant.reset(x0 if x0.size > 1 else float(x0[0]))
    return plant


def initial_position(cfg: PlantConfig) -> np.ndarray:
    """Cylinder positions [m] at t = 0: ``initial_position``, or the IK of ``initial_pose`` (ConfigError
    naming plant.initial_pose if it is not reachable)."""
    if cfg.initial_pose:
        from ehm.kinematics import ToolPose

        ik = build_kinematics(cfg).inverse(ToolPose(*cfg.initial_pose))
        if not ik.reachable:
            raise ConfigError("plant.initial_pose", f"not reachable: {ik.reason}")
        return np.asarray(ik.cylinder_positions, dtype=float)
    return np.asarray(cfg.initial_position, dtype=float)


def cylinder_areas(plant) -> tuple[np.ndarray, np.ndarray]:
    """Head and rod areas [m²] of the plant's cylinders (signal order)."""
    cyls = plant_cylinders(plant)
    return (np.array([c.head_area for c in cyls]), np.array([c.rod_area for c in cyls]))


def plant_cylinders(plant):
    """CylinderGeometry of each of the plant's cylinders (signal order)."""
    if hasattr(plant, "dynamics"):
        return tuple(plant.dynamics.cylinders)
    return (plant.params.geometry,)


def cylinder_geometry(cfg: PlantConfig) -> tuple:
    """CylinderGeometry of each cylinder (signal order) from the plant's machine data, without building
    the plant (the planner needs the areas and strokes only). The plant's initial state is checked as well
    (:func:`initial_position`), so that every node refuses a scenario whose start is impossible."""
    initial_position(cfg)
    if cfg.kind == "cylinder":
        from ehm.plant import CylinderPlantParams

        return (from_mapping(CylinderPlantParams, plant_mapping(cfg), "plant").geometry,)
    from ehm.kinematics.geometry import arm_from_mapping

    return tuple(arm_from_mapping(cfg.machine_mapping(), cfg.machine).geometry.cylinders)


def geometry_arrays(cylinders) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(head areas [m²], rod areas [m²], strokes [m]) of CylinderGeometry objects."""
    return (np.array([c.head_area for c in cylinders]), np.array([c.rod_area for c in cylinders]),
            np.array([c.stroke for c in cylinders]))


def strokes(plant) -> np.ndarray:
    """Stroke [m] of each of the plant's cylinders."""
    return np.array([c.stroke for c in plant_cylinders(plant)])


def build_source(sc: Scenario, kinematics=None):
    if sc.command.mode == "trajectory":   # goals: ehm.command.goal_source (needs strokes and bounds)
        return build_trajectory_source(sc, kinematics)
    from ehm.command import make_setpoint_source

    return make_setpoint_source(sc.command.mode, sc.command.params, kinematics)


def build_planner(sc: Scenario, head_area=None, rod_area=None):
    from ehm.planning import PlannerParams

    p = sc.planner
    extra = {}
    model = None
    if p.bounds == "machine":
        model = machine_model(sc)
        if not p.pump_budget:
            p = dataclasses.replace(p, pump_flow_max=None)
        elif p.pump_flow_max is None:
            p = dataclasses.replace(p, pump_flow_max=model.pump_flow_max)
    if p.pump_flow_max is not None:
        extra = {"pump_flow_max": p.pump_flow_max, "head_area": tuple(float(a) for a in head_area),
                 "rod_area": tuple(float(a) for a in rod_area)}
    params = PlannerParams(period=1.0 / sc.rates.planner, v_min=p.v_min, v_max=p.v_max, a_min=p.a_min,
                           a_max=p.a_max, synchronised=p.synchronised, backend=p.backend, **extra)
    params.validate()
    if len(params.v_min) != len(sc.names):
        raise ValueError(f"planner bounds need {len(sc.names)} entries (one per cylinder {sc.names})")
    from ehm.planning.constrained import wrap_planner
    return wrap_planner(params, p, model)


def machine_model(sc: Scenario):
    """The planner's nominal machine model (data sheets: the scenario's machine and hydraulics files)."""
    from ehm.planning.machine_model import MachineModel

    if sc.plant.kind != "arm" or not sc.plant.hydraulics:
        raise ConfigError("planner.bounds", "bounds: machine needs the arm with its hydraulics file")
    return MachineModel.from_mappings(sc.plant.machine_mapping(), sc.plant.hydraulics_mapping(), sc.plant.machine)


def motion_limits(sc: Scenario):
    """The bounds a trajectory goal must respect (``MotionLimits``): the scenario's planner envelope
    (:func:`planner_envelope`). The one place the command layer and the machine description read them."""
    from ehm.command.trajectory_goal import MotionLimits

    return MotionLimits.of(planner_envelope(sc))


def planner_envelope(sc: Scenario):
    """The state-independent bounds a command may be checked against (e.g. MotionLimits.of(...)): the
    scenario's planner bounds, and with ``bounds: machine`` these caps tightened by the sections'
    velocity bounds (an Envelope with v_min, v_max, a_min, a_max)."""
    from ehm.planning.constrained import envelope_of, static_envelope

    caps = envelope_of(sc.planner)
    return static_envelope(caps, machine_model(sc)) if sc.planner.bounds == "machine" else caps


def build_controller(sc: Scenario):
    from ehm.control import make_controller

    return make_controller(sc.controller.kind, sc.controller.params(), sc.names)


def machine_strokes(cfg: PlantConfig) -> np.ndarray:
    """Stroke [m] of each cylinder, from the machine file (without building the plant)."""
    if cfg.kind == "arm":
        return np.asarray(build_kinematics(cfg).stroke, dtype=float)
    from ehm.plant import CylinderPlantParams

    return np.array([from_mapping(CylinderPlantParams, plant_mapping(cfg), "plant").geometry.stroke])


def build_trajectory_source(sc: Scenario, kinematics=None):
    """The ``trajectory`` command mode's source (its scheduled goals checked from the initial state)."""
    from ehm.command.goal_source import build_trajectory_source as build

    with section("plant"):
        x0 = initial_position(sc.plant)
        stroke = machine_strokes(sc.plant)
    return build(sc.command.trajectory, sc.names, stroke, motion_limits(sc), kinematics, x0)
