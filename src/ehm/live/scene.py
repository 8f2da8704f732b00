"""The 3D scene of the working arm as Foxglove messages (no ROS import).

Built from the machine description (:mod:`ehm.description`) at a cylinder state:

- ``links``: the visuals of the machine's links (boom, arm, tool boxes, …) posed by
  :meth:`~ehm.description.tree.MachineTree.link_poses`;
- the marker descriptions of :class:`~ehm.description.markers.MachineMarkers` — cylinders (barrel and
  rod, in the end-stop colour near a stroke end), payload, the measured and desired tool paths, and the
  tipping state (centre of mass on the ground, the tipping line, a text with the margin) — one
  ``SceneEntity`` per marker namespace;
- the frame transforms of /tf and /tf_static (:meth:`~ehm.description.tree.MachineTree.transforms`) as
  ``foxglove.FrameTransforms``.

Everything is drawn in ``base_link``. :class:`ArmScene` keeps the tool paths between updates.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import numpy as np

from ehm.description import names as N
from ehm.description.markers import MachineMarkers, MarkerParams, MarkerSpec
from ehm.description.tree import MachineTree, quaternion, rpy_matrix

#: Entity ids of the scene (one per marker namespace, plus the links).
ENTITY_IDS = ("links", "cylinders", "payload", "tool_path", "tipping")


def _fg():
    from foxglove import messages as fm

    return fm


def timestamp(t_ns: int):
    fm = _fg()
    return fm.Timestamp(sec=int(t_ns // 1_000_000_000), nsec=int(t_ns % 1_000_000_000))


def _pose(position, orientation):
    fm = _fg()
    return fm.Pose(position=fm.Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                   orientation=fm.Quaternion(x=float(orientation[0]), y=float(orientation[1]),
                                             z=float(orientation[2]), w=float(orientation[3])))


def _color(rgba):
    return _fg().Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _point(p):
    return _fg().Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def primitive(spec: MarkerSpec):
    """(kind, Foxglove primitive) of one marker description; kind is the SceneEntity field it goes to
    (cylinders, spheres, lines, texts)."""
    fm = _fg()
    pose = _pose(spec.position, spec.orientation)
    size = fm.Vector3(x=float(spec.scale[0]), y=float(spec.scale[1]), z=float(spec.scale[2]))
    if spec.type == "cylinder":
        return "cylinders", fm.CylinderPrimitive(pose=pose, size=size, bottom_scale=1.0, top_scale=1.0,
                                                 color=_color(spec.color))
    if spec.type == "sphere":
        return "spheres", fm.SpherePrimitive(pose=pose, size=size, color=_color(spec.color))
    if spec.type in ("line_strip", "line_list"):
        kind = fm.LinePrimitiveLineType.LineStrip if spec.type == "line_strip" else fm.LinePrimitiveLineType.LineList
        return "lines", fm.LinePrimitive(type=kind, pose=pose, thickness=float(spec.scale[0]), scale_invariant=False,
                                         points=[_point(p) for p in spec.points], color=_color(spec.color))
    if spec.type == "text_view_facing":
        return "texts", fm.TextPrimitive(pose=pose, billboard=True, font_size=float(spec.scale[2]),
                                         scale_invariant=False, color=_color(spec.color), text=spec.text)
    raise ValueError(f"marker type {spec.type!r} has no Foxglove primitive")


class ArmScene:
    """The arm's scene at a cylinder state.

    Parameters
    ----------
    tree : MachineTree
    params : MarkerParams
    """

    def __init__(self, tree: MachineTree, params: MarkerParams):
        self.tree = tree
        self.markers = MachineMarkers(tree, params)
        self._cylinder_links = {lk for c in tree.cylinder_names for lk in N.cylinder_links(c)}

    def offer_tool_poses(self, measured_xz: Optional[Sequence[float]], desired_xz: Optional[Sequence[float]]):
        """Add tool-tip positions (x, z) [m] to the measured / desired paths (None: none this time)."""
        p = self.markers
        if measured_xz is not None:
            p.measured_path.add(float(measured_xz[0]), float(measured_xz[1]))
        if desired_xz is not None:
            p.desired_path.add(float(desired_xz[0]), float(desired_xz[1]))

    def tool_tip(self, x_cyl) -> tuple[float, float]:
        """Tool-tip position (x, z) [m] in base_link at the cylinder positions."""
        T = self.tree.link_poses(x_cyl)[N.TOOL_TIP_FRAME]
        return float(T[0, 3]), float(T[2, 3])

    def link_primitives(self, x_cyl) -> dict[str, list]:
        """The visuals of the links (not the cylinders: their markers draw them) as Foxglove primitives."""
        fm = _fg()
        poses = self.tree.link_poses(x_cyl)
        mats = self.tree.visual.materials
        out = {"cubes": [], "cylinders": [], "spheres": []}
        for link in self.tree.links:
            if link.name in self._cylinder_links or link.name == N.PAYLOAD_FRAME:   # drawn by the markers
                continue
            for v in link.visuals:
                V = np.eye(4)
                V[:3, :3] = rpy_matrix(v.rpy)
                V[:3, 3] = v.xyz
                T = poses[link.name] @ V
                pose = _pose(T[:3, 3], quaternion(T[:3, :3]))
                colour = _color(mats.get(v.material, mats["steel"]))
                if v.shape == "box":
                    out["cubes"].append(fm.CubePrimitive(pose=pose, size=fm.Vector3(
                        x=float(v.size[0]), y=float(v.size[1]), z=float(v.size[2])), color=colour))
                elif v.shape == "cylinder":
                    d = 2.0 * float(v.size[0])
                    out["cylinders"].append(fm.CylinderPrimitive(pose=pose, size=fm.Vector3(
                        x=d, y=d, z=float(v.size[1])), bottom_scale=1.0, top_scale=1.0, color=colour))
                else:
                    d = 2.0 * float(v.size[0])
                    out["spheres"].append(fm.SpherePrimitive(pose=pose, size=fm.Vector3(x=d, y=d, z=d),
                                                             color=colour))
        return out

    def update(self, x_cyl, t_ns: int, tipping_moment: Optional[float] = None):
        """The ``foxglove.SceneUpdate`` at cylinder positions x_cyl (3,) [m], stamp t_ns [ns] and the
        tipping moment [N m] (None: the plant model's static one at this pose)."""
        fm = _fg()
        x = np.asarray(x_cyl, dtype=float)
        if x.shape != (len(self.tree.cylinder_names),) or not np.all(np.isfinite(x)):
            raise ValueError(f"need {len(self.tree.cylinder_names)} finite cylinder positions, got {x_cyl!r}")
        stamp = timestamp(t_ns)
        groups: dict[str, dict[str, list]] = {"links": self.link_primitives(x)}
        if tipping_moment is not None and not math.isfinite(tipping_moment):
            tipping_moment = None
        for spec in self.markers.markers(x, tipping_moment):
            kind, prim = primitive(spec)
            groups.setdefault(spec.ns, {}).setdefault(kind, []).append(prim)
        entities = [fm.SceneEntity(timestamp=stamp, frame_id=N.BASE_FRAME, id=ns, frame_locked=True, **prims)
                    for ns, prims in groups.items()]
        return fm.SceneUpdate(entities=entities)

    def tipping(self, x_cyl, tipping_moment: Optional[float] = None):
        """The :class:`~ehm.description.markers.TippingState` at this state."""
        return self.markers.state(np.asarray(x_cyl, dtype=float), tipping_moment)

    def frame_transforms(self, x_cyl, t_ns: int, static: bool = True):
        """``foxglove.FrameTransforms`` of /tf (and /tf_static with ``static``) at the cylinder positions."""
        fm = _fg()
        stamp = timestamp(t_ns)
        tfs = list(self.tree.transforms(np.asarray(x_cyl, dtype=float)))
        if static:
            tfs = list(self.tree.static_transforms()) + tfs
        return fm.FrameTransforms(transforms=[
            fm.FrameTransform(timestamp=stamp, parent_frame_id=t.parent, child_frame_id=t.child,
                              translation=fm.Vector3(x=t.translation[0], y=t.translation[1], z=t.translation[2]),
                              rotation=fm.Quaternion(x=t.rotation[0], y=t.rotation[1], z=t.rotation[2],
                                                     w=t.rotation[3]))
            for t in tfs])


def load_scene(machine, hydraulics, visual="config/description/visual.yaml", planner=None) -> ArmScene:
    """The scene of a machine YAML, its hydraulics YAML and the visual YAML (sections ``visual`` and
    ``markers``). Raises :class:`ehm.config.ConfigError` for missing or invalid files/keys."""
    from ehm.config import load
    from ehm.description.tree import load_tree

    return ArmScene(load_tree(machine, hydraulics, visual, planner), load(MarkerParams, visual, "markers"))


def scene_from_scenario(mapping) -> Callable:
    """``scene_for(names)`` for a scenario mapping: the arm's scene from its machine and hydraulics files
    (None for the rig)."""
    from ehm.sim.scenario import scenario_from_mapping

    sc = scenario_from_mapping(mapping)

    def scene_for(names):
        if sc.plant.kind != "arm":
            return None
        return load_scene(sc.plant.machine, sc.plant.hydraulics, planner=sc.planner)

    return scene_for


#: The arm's files used when no scenario is given and the graph publishes the arm's cylinders.
DEFAULT_ARM = ("config/machine/wheel_loader_arm.yaml", "config/machine/wheel_loader_hydraulics.yaml")


def default_scene(names):
    """The default arm's scene if ``names`` are the arm's cylinders, else None."""
    from ehm.kinematics import ARM_CYLINDER_NAMES

    if tuple(names) != tuple(ARM_CYLINDER_NAMES):
        return None
    return load_scene(*DEFAULT_ARM)
