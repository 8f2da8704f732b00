"""Marker descriptions of the machine as plain data (no ROS import): the node side turns each
:class:`MarkerSpec` into one ``visualization_msgs/Marker`` (same field names: ns, id, type, frame_id,
pose, scale, color, points, text) of a ``MarkerArray``.

- ``cylinders``: per cylinder its barrel (from the parent pin, drawn at the bore) and its rod (ending at
  the child pin, drawn at the rod diameter), as CYLINDER markers along the pin-to-pin line; a cylinder
  within ``end_stop_warning`` of an end of its stroke is drawn in the end-stop colour;
- ``payload``: a sphere at the payload point;
- ``tool_path``: LINE_STRIPs of the measured and the desired tool tip (:class:`ToolPath` keeps them);
- ``tipping``: a sphere on the ground below the effective centre of mass and a line along the front
  axle (the tipping line), coloured by :func:`tipping_state`, and a text with the margin.
All in ``base_link``.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Literal, Optional

import numpy as np

from ehm.description import names as N
from ehm.description.tree import MachineTree, quaternion

RGBA = tuple[float, float, float, float]
IDENTITY = (0.0, 0.0, 0.0, 1.0)
#: |sin| of the angle below which a segment counts as parallel to +z (its marker needs no rotation).
PARALLEL_TOLERANCE = 1e-12


@dataclass(frozen=True)
class MarkerParams:
    """Section ``markers`` of ``config/description/visual.yaml`` (lengths [m], colours r, g, b, a)."""

    end_stop_warning: float
    end_stop_colour: RGBA
    measured_path_colour: RGBA
    desired_path_colour: RGBA
    path_width: float
    path_points: int
    path_spacing: float
    tipping_warning_margin: float
    stable_colour: RGBA
    warning_colour: RGBA
    tipping_colour: RGBA
    centre_of_mass_radius: float
    axle_half_width: float

    def validate(self) -> None:
        for key in ("end_stop_warning", "path_width", "path_spacing", "tipping_warning_margin",
                    "centre_of_mass_radius", "axle_half_width"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"'{key}' must be finite and > 0 [m], got {v}")
        if not self.path_points >= 2:
            raise ValueError(f"'path_points' must be >= 2, got {self.path_points}")
        for key in ("end_stop_colour", "measured_path_colour", "desired_path_colour", "stable_colour",
                    "warning_colour", "tipping_colour"):
            if not all(0.0 <= c <= 1.0 for c in getattr(self, key)):
                raise ValueError(f"'{key}' must be 4 numbers in [0, 1]")

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class MarkerSpec:
    """One marker: ``type`` as visualization_msgs/Marker (cylinder, sphere, line_strip, line_list,
    text_view_facing); pose = position (x, y, z) [m] and orientation (x, y, z, w); scale (x, y, z) [m]
    (lines: x = width; text: z = height); color (r, g, b, a); points for lines."""

    ns: str
    id: int
    type: Literal["cylinder", "sphere", "line_strip", "line_list", "text_view_facing"]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    color: RGBA
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ""
    frame_id: str = N.BASE_FRAME


@dataclass(frozen=True)
class TippingState:
    """state: 'stable' | 'warning' | 'tipping'; margin [m]: how far the effective centre of mass lies
    behind the front axle (negative: in front of it); centre_x [m]: its x in base_link."""

    state: Literal["stable", "warning", "tipping"]
    margin: float
    centre_x: float


def tipping_state(tipping_moment: float, total_mass: float, gravity: float, warning_margin: float) -> TippingState:
    """Classify a tipping moment about the front axle (HydraulicState.tipping_moment [N m], positive = forward).

    The moment is that of the whole machine's weight acting at the effective centre of mass
    x_c = M / (m g) (static: the true centre of mass; with the arm's d'Alembert forces included it moves);
    the machine tips over the front axle (x = 0) when x_c >= 0. margin = −x_c.
    """
    if not (math.isfinite(tipping_moment) and total_mass > 0 and gravity > 0):
        raise ValueError(f"need a finite moment and positive mass and gravity, got {tipping_moment}, {total_mass}, "
                         f"{gravity}")
    xc = tipping_moment / (total_mass * gravity)
    margin = -xc
    state = "tipping" if margin <= 0.0 else ("warning" if margin < warning_margin else "stable")
    return TippingState(state, margin, xc)


class ToolPath:
    """The recent tool-tip positions (x, z) [m]: at most ``capacity`` points, a new one kept once the tip
    moved ``spacing`` from the last kept one."""

    def __init__(self, capacity: int, spacing: float):
        self.spacing = float(spacing)
        self._pts: collections.deque = collections.deque(maxlen=int(capacity))

    def add(self, x: float, z: float) -> bool:
        """Offer a position; True if it was kept. Non-finite positions are ignored."""
        if not (math.isfinite(x) and math.isfinite(z)):
            return False
        if self._pts and math.hypot(x - self._pts[-1][0], z - self._pts[-1][1]) < self.spacing:
            return False
        self._pts.append((float(x), float(z)))
        return True

    def clear(self) -> None:
        self._pts.clear()

    @property
    def points(self) -> tuple[tuple[float, float, float], ...]:
        return tuple((x, 0.0, z) for x, z in self._pts)


def _segment_marker(ns: str, mid: int, a, b, diameter: float, color: RGBA) -> MarkerSpec:
    """A CYLINDER marker from point a to b (3-vectors [m]): centred, its z-axis along b − a."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    length = float(np.linalg.norm(d))
    z = d / length if length > 0 else np.array([0.0, 0.0, 1.0])
    # rotation taking +z onto z (about the axis z0 × z)
    z0 = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z0, z)
    s, c = float(np.linalg.norm(axis)), float(np.dot(z0, z))
    if s < PARALLEL_TOLERANCE:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        from ehm.description.tree import rotation

        R = rotation(axis / s, math.atan2(s, c))
    return MarkerSpec(ns, mid, "cylinder", tuple(float(v) for v in 0.5 * (a + b)), quaternion(R),
                      (diameter, diameter, length), color)


class MachineMarkers:
    """Builds the machine's markers from its state.

    Parameters
    ----------
    tree : MachineTree
    params : MarkerParams
    """

    def __init__(self, tree: MachineTree, params: MarkerParams):
        self.tree = tree
        self.params = params
        self.measured_path = ToolPath(params.path_points, params.path_spacing)
        self.desired_path = ToolPath(params.path_points, params.path_spacing)
        mats = tree.visual.materials
        self._barrel, self._rod, self._payload = mats["barrel"], mats["rod"], mats["payload"]

    def update_paths(self, measured_pose=None, desired_pose=None) -> None:
        """Offer tool poses (anything with .x, .z [m]) to the measured / desired paths."""
        if measured_pose is not None:
            self.measured_path.add(measured_pose.x, measured_pose.z)
        if desired_pose is not None:
            self.desired_path.add(desired_pose.x, desired_pose.z)

    def state(self, x_cyl, tipping_moment: Optional[float] = None) -> TippingState:
        """The tipping state at the cylinder positions (moment None: the plant model's static one)."""
        dyn = self.tree.dynamics
        if tipping_moment is None:
            tipping_moment = dyn.tipping_moment(self.tree.kinematics.joint_angles(x_cyl))
        return tipping_state(float(tipping_moment), self.tree.total_mass, dyn.gravity_acceleration,
                             self.params.tipping_warning_margin)

    def markers(self, x_cyl, tipping_moment: Optional[float] = None) -> list[MarkerSpec]:
        """All markers at the cylinder positions x_cyl (3,) [m] and the tipping moment [N m] (None:
        the static one of the plant's model at this pose)."""
        p = self.params
        tree = self.tree
        poses = tree.link_poses(x_cyl)
        out = []
        geo = tree.description.geometry
        for i, cname in enumerate(tree.cylinder_names):
            cyl = geo.cylinders[i]
            barrel, rod = N.cylinder_links(cname)
            pin_a = poses[barrel][:3, 3]
            pin_b = poses[rod][:3, 3]
            u = poses[barrel][:3, 0]
            x = float(np.asarray(x_cyl, dtype=float)[i])
            near_end = x <= p.end_stop_warning or x >= cyl.stroke - p.end_stop_warning
            out.append(_segment_marker("cylinders", 2 * i, pin_a, pin_a + cyl.retracted_length * u, cyl.bore,
                                       p.end_stop_colour if near_end else self._barrel))
            out.append(_segment_marker("cylinders", 2 * i + 1, pin_b - cyl.stroke * u, pin_b, cyl.rod,
                                       p.end_stop_colour if near_end else self._rod))
        pay = poses[N.PAYLOAD_FRAME][:3, 3]
        d = 2.0 * tree.visual.payload_radius
        out.append(MarkerSpec("payload", 0, "sphere", tuple(float(v) for v in pay), IDENTITY, (d, d, d),
                              self._payload))
        for mid, path, colour in ((0, self.measured_path, p.measured_path_colour),
                                  (1, self.desired_path, p.desired_path_colour)):
            out.append(MarkerSpec("tool_path", mid, "line_strip", (0.0, 0.0, 0.0), IDENTITY,
                                  (p.path_width, 0.0, 0.0), colour, path.points))
        out += self._tipping(x_cyl, tipping_moment)
        return out

    def _tipping(self, x_cyl, moment) -> list[MarkerSpec]:
        p = self.params
        st = self.state(x_cyl, moment)
        colour = {"stable": p.stable_colour, "warning": p.warning_colour, "tipping": p.tipping_colour}[st.state]
        r = 2.0 * p.centre_of_mass_radius
        w = p.axle_half_width
        return [
            MarkerSpec("tipping", 0, "sphere", (st.centre_x, 0.0, 0.0), IDENTITY, (r, r, r), colour),
            MarkerSpec("tipping", 1, "line_list", (0.0, 0.0, 0.0), IDENTITY, (p.path_width, 0.0, 0.0), colour,
                       ((0.0, -w, 0.0), (0.0, w, 0.0))),
            MarkerSpec("tipping", 2, "text_view_facing", (st.centre_x, 0.0, 2.0 * r), IDENTITY, (0.0, 0.0, r),
                       colour, text=f"{st.state}: centre of mass {st.margin:+.3f} m behind the front axle"),
        ]
