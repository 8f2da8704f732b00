"""The single-cylinder rig as ROS tools draw it (no ROS import): a vertical cylinder lifting its moving
mass (``config/machine/single_cylinder.yaml``: the constant load is the mass's weight pushing the rod in).

``base_link`` → ``cylinder_cylinder_barrel`` (fixed, along +z) → ``cylinder_cylinder_rod`` (prismatic
joint ``cylinder``: value = rod extension x [m], limits [0, stroke]; the rod frame at the rod's end) →
``payload`` (fixed, the moving mass as a point mass). Same interface as
:class:`~ehm.description.tree.MachineTree` where the node and :func:`~ehm.description.urdf.to_urdf` use it:
``links``, ``joints``, ``visual``, ``joint_values``, ``transforms``, ``static_transforms``, ``link_poses``;
:class:`RigMarkers` draws barrel, rod and mass.
"""

from __future__ import annotations

import numpy as np

from ehm.description import names as N
from ehm.description.markers import IDENTITY, MarkerParams, MarkerSpec, _segment_marker
from ehm.description.tree import (FrameTransform, Inertial, Joint, JointStateData, Link, MachineTree, Visual,
                                  VisualParams)

#: The rig's only cylinder (its name on /ehm/cylinder_states, and its joint on /joint_states).
RIG_CYLINDER = "cylinder"


class RigTree:
    """Links and joints of the rig.

    Parameters
    ----------
    geometry : CylinderGeometry
        bore, rod [m] diameters, stroke [m].
    mass : float
        The moving mass [kg] (drawn and listed as the payload).
    force, velocity : float
        URDF limits of the prismatic joint: the largest force [N] and speed [m/s].
    visual : VisualParams
    """

    def __init__(self, geometry, mass: float, force: float, velocity: float, visual: VisualParams):
        self.geometry, self.visual = geometry, visual
        self.cylinder_names = (RIG_CYLINDER,)
        stroke = float(geometry.stroke)
        barrel, rod = N.cylinder_links(RIG_CYLINDER)
        r = visual.payload_radius
        self.links = (
            Link(N.BASE_FRAME),
            Link(barrel, None, (Visual("cylinder", (0.5 * geometry.bore, stroke), (0.0, 0.0, 0.5 * stroke),
                                       material="barrel"),)),
            Link(rod, None, (Visual("cylinder", (0.5 * geometry.rod, stroke), (0.0, 0.0, -0.5 * stroke),
                                    material="rod"),)),
            Link(N.PAYLOAD_FRAME, Inertial(float(mass), (0.0, 0.0, 0.0)), (Visual("sphere", (r,), material="payload"),)),
        )
        self.joints = (
            Joint("cylinder_barrel_joint", "fixed", N.BASE_FRAME, barrel, (0.0, 0.0, 0.0)),
            Joint(RIG_CYLINDER, "prismatic", barrel, rod, (0.0, 0.0, stroke), axis=(0.0, 0.0, 1.0), lower=0.0,
                  upper=stroke, effort=float(force), velocity=float(velocity)),
            Joint("payload_joint", "fixed", rod, N.PAYLOAD_FRAME, (0.0, 0.0, r)),
        )
        self.movable_joints = (self.joints[1],)
        self.total_mass = float(mass)

    def joint_values(self, x_cyl, xd_cyl=None, force=None) -> JointStateData:
        """/joint_states: the prismatic joint ``cylinder`` = x [m], ẋ [m/s], force [N] (if given)."""
        x = float(np.asarray(x_cyl, dtype=float).reshape(-1)[0])
        v = 0.0 if xd_cyl is None else float(np.asarray(xd_cyl, dtype=float).reshape(-1)[0])
        eff = () if force is None else (float(np.asarray(force, dtype=float).reshape(-1)[0]),)
        return JointStateData((RIG_CYLINDER,), (x,), (v,), eff)

    def transforms(self, x_cyl) -> list[FrameTransform]:
        return [MachineTree._transform(self.joints[1], float(np.asarray(x_cyl, dtype=float).reshape(-1)[0]))]

    def static_transforms(self) -> list[FrameTransform]:
        return [MachineTree._transform(j, 0.0) for j in self.joints if not j.movable]

    def link_poses(self, x_cyl) -> dict[str, np.ndarray]:
        from ehm.description.tree import joint_matrix

        x = float(np.asarray(x_cyl, dtype=float).reshape(-1)[0])
        poses = {N.BASE_FRAME: np.eye(4)}
        for j in self.joints:
            poses[j.child] = poses[j.parent] @ joint_matrix(j, x if j.movable else 0.0)
        return poses


class RigMarkers:
    """Markers of the rig: barrel and rod (end-stop colour near a stroke end) and the moving mass."""

    def __init__(self, tree: RigTree, params: MarkerParams):
        self.tree, self.params = tree, params
        mats = tree.visual.materials
        self._barrel, self._rod, self._payload = mats["barrel"], mats["rod"], mats["payload"]

    def update_paths(self, measured_pose=None, desired_pose=None) -> None:
        """The rig has no tool path."""

    def markers(self, x_cyl, tipping_moment=None) -> list[MarkerSpec]:
        g, p = self.tree.geometry, self.params
        x = float(np.asarray(x_cyl, dtype=float).reshape(-1)[0])
        poses = self.tree.link_poses(x)
        barrel, rod = N.cylinder_links(RIG_CYLINDER)
        top = poses[barrel][:3, 3] + np.array([0.0, 0.0, g.stroke])
        end = poses[rod][:3, 3]
        near_end = x <= p.end_stop_warning or x >= g.stroke - p.end_stop_warning
        d = 2.0 * self.tree.visual.payload_radius
        return [
            _segment_marker("cylinders", 0, poses[barrel][:3, 3], top, g.bore,
                            p.end_stop_colour if near_end else self._barrel),
            _segment_marker("cylinders", 1, end - np.array([0.0, 0.0, g.stroke]), end, g.rod,
                            p.end_stop_colour if near_end else self._rod),
            MarkerSpec("payload", 0, "sphere", tuple(float(v) for v in poses[N.PAYLOAD_FRAME][:3, 3]), IDENTITY,
                       (d, d, d), self._payload),
        ]


def load_rig(plant_params, visual, velocity: float) -> RigTree:
    """The rig of its plant parameters (:class:`~ehm.plant.CylinderPlantParams`): force limit = supply
    pressure × head area; ``velocity`` [m/s] the joint's speed limit (the planner's bounds)."""
    from ehm.config import load

    g = plant_params.geometry
    force = plant_params.valve.supply_pressure * g.head_area
    return RigTree(g, plant_params.mass, force, velocity, load(VisualParams, visual, "visual"))
