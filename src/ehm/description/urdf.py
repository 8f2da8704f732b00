"""URDF text of a :class:`~ehm.description.tree.MachineTree` (no ROS import).

The links and joints are the tree's, in its order; materials are declared once at the robot level.
Numbers are written with ``repr`` precision (round-trips exactly), so a parser reads back the tree's values.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ehm.description.tree import MachineTree, Visual


def _v(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _origin(parent: ET.Element, xyz, rpy) -> None:
    ET.SubElement(parent, "origin", xyz=_v(xyz), rpy=_v(rpy))


def _geometry(parent: ET.Element, vis: Visual) -> None:
    g = ET.SubElement(parent, "geometry")
    if vis.shape == "box":
        ET.SubElement(g, "box", size=_v(vis.size))
    elif vis.shape == "cylinder":
        ET.SubElement(g, "cylinder", radius=repr(float(vis.size[0])), length=repr(float(vis.size[1])))
    else:
        ET.SubElement(g, "sphere", radius=repr(float(vis.size[0])))


def to_urdf(tree: MachineTree, robot_name: str, comment: str = "") -> str:
    """The URDF document (XML text) of ``tree``; ``comment`` goes into an XML comment at the top."""
    robot = ET.Element("robot", name=robot_name)
    if comment:
        robot.append(ET.Comment(f" {comment.strip()} "))
    for name, rgba in tree.visual.materials.items():
        m = ET.SubElement(robot, "material", name=name)
        ET.SubElement(m, "color", rgba=_v(rgba))
    for link in tree.links:
        el = ET.SubElement(robot, "link", name=link.name)
        if link.inertial is not None:
            i = link.inertial
            ine = ET.SubElement(el, "inertial")
            _origin(ine, i.com, (0.0, 0.0, 0.0))
            ET.SubElement(ine, "mass", value=repr(float(i.mass)))
            ET.SubElement(ine, "inertia", ixx=repr(i.ixx), ixy=repr(i.ixy), ixz=repr(i.ixz), iyy=repr(i.iyy),
                          iyz=repr(i.iyz), izz=repr(i.izz))
        for vis in link.visuals:
            v = ET.SubElement(el, "visual")
            _origin(v, vis.xyz, vis.rpy)
            _geometry(v, vis)
            ET.SubElement(v, "material", name=vis.material)
    for j in tree.joints:
        el = ET.SubElement(robot, "joint", name=j.name, type=j.type)
        _origin(el, j.xyz, j.rpy)
        ET.SubElement(el, "parent", link=j.parent)
        ET.SubElement(el, "child", link=j.child)
        if j.movable:
            ET.SubElement(el, "axis", xyz=_v(j.axis))
        if j.type in ("revolute", "prismatic"):
            ET.SubElement(el, "limit", lower=repr(j.lower), upper=repr(j.upper), effort=repr(j.effort),
                          velocity=repr(j.velocity))
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
