"""What the description node publishes, and when (no ROS import): the machine's joint states and /tf
transforms at ``joint_states`` Hz, its markers at ``markers`` Hz, from the measured cylinder states,
the desired tool pose (the tipping state from the plant model's static moment at the measured pose). The node only converts the data to messages.

Publication instants are on a grid of the graph's clock (stamps [ns]): a state is published if its stamp
reached the next grid instant after the last published one, so in lockstep (states every 1 ms, or every
10 ms at the planner rate) the published stamps are exact multiples of the period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class DescriptionConfig:
    """Parameters section ``description`` of the description node: visual = the drawing/publishing file."""

    visual: str = "config/description/visual.yaml"


@dataclass(frozen=True)
class PublishRates:
    """Section ``publishing`` of ``config/description/visual.yaml``: joint_states, markers [Hz] (> 0)."""

    joint_states: float
    markers: float

    def validate(self) -> None:
        for key in ("joint_states", "markers"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"'{key}' must be a rate > 0 [Hz], got {v}")

    def __post_init__(self):
        self.validate()


class Grid:
    """Instants k·period [ns]: :meth:`due` says whether a stamp reached the next one; :meth:`take` moves on."""

    def __init__(self, rate_hz: float):
        self.period = max(1, int(round(NS_PER_S / float(rate_hz))))
        self.next = 0

    def due(self, ns: int) -> bool:
        return ns >= self.next

    def take(self, ns: int) -> None:
        self.next = (ns // self.period + 1) * self.period


class MachineView:
    """The machine's published state.

    Parameters
    ----------
    tree : MachineTree or RigTree
    markers : MachineMarkers or RigMarkers
    rates : PublishRates
    """

    def __init__(self, tree, markers, rates: PublishRates):
        self.tree, self.marker_builder, self.rates = tree, markers, rates
        self.joint_grid, self.marker_grid = Grid(rates.joint_states), Grid(rates.markers)
        self.kinematics = getattr(tree, "kinematics", None)

    def wants_state(self, ns: int) -> bool:
        return self.joint_grid.due(ns)

    def set_desired_pose(self, pose) -> None:
        """The desired tool pose (.x, .z [m]) for the desired tool path."""
        self.marker_builder.update_paths(desired_pose=pose)

    def state(self, ns: int, x, xd, force=None):
        """For a measured cylinder state stamped ``ns`` [ns] (x [m], ẋ [m/s], forces [N]): (joint states,
        /tf transforms, markers or None) if due, else None."""
        if not self.joint_grid.due(ns):
            return None
        self.joint_grid.take(ns)
        js = self.tree.joint_values(x, xd, force)
        tf = self.tree.transforms(x)
        if self.kinematics is not None:
            self.marker_builder.update_paths(measured_pose=self.kinematics.forward(x))
        markers = None
        if self.marker_grid.due(ns):
            self.marker_grid.take(ns)
            markers = self.marker_builder.markers(x)   # tipping: the model's static moment at x
        return js, tf, markers


def build_view(sc, visual_file):
    """(MachineView, URDF text) of a scenario: the arm's tree or the rig's."""
    from ehm.config import from_mapping, load
    from ehm.description.markers import MachineMarkers, MarkerParams
    from ehm.description.urdf import to_urdf
    from ehm.description.view import MachineView, PublishRates
    from ehm.sim.build import motion_limits
    from ehm.sim import build
    from ehm.sim.scenario import resolve_path

    visual = resolve_path(visual_file)
    limits = motion_limits(sc)
    params = load(MarkerParams, visual, "markers")
    if sc.plant.kind == "arm":   # the machine data as the plant reads them (inline in a resolved scenario)
        from ehm.description.tree import CylinderRatings, MachineTree, VisualParams
        from ehm.kinematics.geometry import arm_from_mapping
        from ehm.plant.load_sensing import LoadSensingParams
        from ehm.sim.scenario import deep_merge

        desc = arm_from_mapping(sc.plant.machine_mapping(), sc.plant.machine)
        data = sc.plant.hydraulics_mapping()
        hyd = from_mapping(LoadSensingParams, deep_merge(data.get("hydraulics", data), sc.plant.overrides),
                           "plant.hydraulics")
        ratings = CylinderRatings.from_hydraulics(hyd, desc.geometry.cylinders).with_planner_velocity(limits)
        tree = MachineTree(desc, ratings, load(VisualParams, visual, "visual"))
        markers = MachineMarkers(tree, params)
        name = "wheel_loader_arm"
    else:
        from ehm.description.rig import RigMarkers, load_rig
        from ehm.plant import CylinderPlantParams

        plant = from_mapping(CylinderPlantParams, build.plant_mapping(sc.plant), "plant")
        tree = load_rig(plant, visual, min(-limits.v_min[0], limits.v_max[0]))
        markers = RigMarkers(tree, params)
        name = "single_cylinder_rig"
    urdf = to_urdf(tree, name, f"Generated by the ehm description node from {sc.plant.machine} (scenario "
                               f"{sc.name}); velocity limits from the planner bounds.")
    return MachineView(tree, markers, load(PublishRates, visual, "publishing")), urdf
