"""Machine geometry shared by the kinematics (command layer) and the plant (actuation layer).

All lengths in metres. A cylinder's *position* x is its rod extension from fully retracted
(docs/design.md), so its pin-to-pin length is ``retracted_length + x`` with 0 <= x <= stroke.
"""

from __future__ import annotations

import math
import typing
from pathlib import Path
from dataclasses import dataclass


@dataclass(frozen=True)
class CylinderGeometry:
    """Dimensions of one single-rod cylinder.

    bore: piston diameter [m]; rod: rod diameter [m]; stroke: usable stroke [m];
    retracted_length: pin-to-pin length at x = 0 [m] (0 for a rig without pins).
    """

    bore: float
    rod: float
    stroke: float
    retracted_length: float = 0.0

    def validate(self) -> None:
        if not (self.bore > 0 and self.rod > 0 and self.stroke > 0):
            raise ValueError(f"bore, rod and stroke must be > 0 (got {self.bore}, {self.rod}, {self.stroke})")
        if self.rod >= self.bore:
            raise ValueError(f"rod diameter {self.rod} must be smaller than the bore {self.bore}")
        if self.retracted_length < 0:
            raise ValueError(f"retracted_length must be >= 0, got {self.retracted_length}")

    def __post_init__(self):
        self.validate()

    @property
    def head_area(self) -> float:
        """Piston (head-side) area A1 [m²]."""
        return math.pi * self.bore ** 2 / 4.0

    @property
    def rod_area(self) -> float:
        """Annulus (rod-side) area A2 [m²]."""
        return math.pi * (self.bore ** 2 - self.rod ** 2) / 4.0


# ---------------------------------------------------------------------------------------------------
# Working-arm description (boom, arm, tool) -- our documented assumption, see
# config/machine/wheel_loader_arm.yaml. Planar model in the x-z plane of ``base_link``.
#
# Frames (all planar, coordinates (x, z) [m]):
#   base_link : x forward, z up, origin on the ground below the front wheel axle.
#   boom frame: origin at the boom pivot O (a point of base_link), x-axis from O to the arm pin A.
#   arm frame : origin at the arm pin A, x-axis from A to the tool pin B.
#   tool frame: origin at the tool pin B, x-axis from B to the tool tip T (the tool reference point).
#   In every frame the second axis is the first rotated by +90 deg in the x-z plane (towards +z).
# Joint angles q = (q1, q2, q3) [rad]: q1 = boom relative to base_link, q2 = arm relative to boom,
# q3 = tool relative to arm, each measured from the parent x-axis towards +z ("elevation" sense,
# i.e. a rotation about -y). The absolute tool angle is q1 + q2 + q3; the tool *pitch* is a rotation
# about +y, so pitch = -(q1 + q2 + q3): positive pitch turns the tool's x-axis towards -z (tip down).
# ---------------------------------------------------------------------------------------------------


#: Names of the working-arm cylinders, in joint order.
ARM_CYLINDER_NAMES: tuple[str, str, str] = ("boom", "arm", "tilt")


def _check_point(name: str, p) -> None:
    if len(p) != 2 or not all(math.isfinite(float(v)) for v in p):
        raise ValueError(f"{name} must be two finite numbers (x, z) [m], got {p!r}")


class _PerJoint:
    """Mixin: a (boom, arm, tilt) dataclass that behaves like the tuple of its three fields."""

    def _items(self) -> tuple:
        return (self.boom, self.arm, self.tilt)

    def __iter__(self):
        return iter(self._items())

    def __getitem__(self, i):
        return self._items()[i]

    def __len__(self) -> int:
        return 3


@dataclass(frozen=True)
class ArmCylinders(_PerJoint):
    """The three working-arm cylinders; behaves like the tuple ``(boom, arm, tilt)``."""

    boom: CylinderGeometry
    arm: CylinderGeometry
    tilt: CylinderGeometry


@dataclass(frozen=True)
class CylinderMount:
    """Where one cylinder is pinned: between the parent body and the child body of its joint.

    parent_pin: cylinder pin on the parent body, in the parent frame [m] (for the boom cylinder the
        parent is the machine frame and the point is in base_link);
    child_pin: cylinder pin on the child body, in the child frame (origin = the joint pivot) [m];
    extension_increases_angle: True if extending the cylinder increases the joint angle.
    """

    parent_pin: tuple[float, float]
    child_pin: tuple[float, float]
    extension_increases_angle: bool

    def validate(self) -> None:
        _check_point("parent_pin", self.parent_pin)
        _check_point("child_pin", self.child_pin)

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class ArmMounts(_PerJoint):
    """The three cylinder mounts, in joint order (boom, arm, tilt)."""

    boom: CylinderMount
    arm: CylinderMount
    tilt: CylinderMount


class CylinderTriangle(typing.NamedTuple):
    """Law-of-cosines triangle (joint pivot, parent pin, child pin) of one cylinder.

    With phi = q + offset the pin-to-pin length is L = sqrt(a² + b² - 2ab cos(phi)) and, inversely,
    q = -offset + sign * acos((a² + b² - L²) / (2ab)) (then wrapped into the joint's window).
    a: pivot-to-parent-pin distance [m]; b: pivot-to-child-pin distance [m]; offset [rad];
    sign: +1 if phi lies in (0, pi) over the stroke (extension increases q), -1 if in (-pi, 0).
    """

    a: float
    b: float
    offset: float
    sign: float


@dataclass(frozen=True)
class ArmGeometry:
    """Planar geometry of the working arm (boom, arm, tool) and its three cylinders.

    Parameters
    ----------
    cylinders : ArmCylinders
        Bore, rod, stroke, retracted (pin-to-pin) length of the boom, arm and tilt cylinders [m].
    mounts : ArmMounts
        Cylinder pin positions (see :class:`CylinderMount`) [m].
    boom_pivot : (x, z)
        Boom pivot O in base_link [m].
    boom_length, arm_length, tool_length : float
        O to arm pin A, A to tool pin B, B to tool tip T [m].

    Raises
    ------
    ValueError
        Non-positive lengths; a cylinder that would pass through a collinear (zero moment arm)
        position within its stroke; an arm-joint range containing the straight/folded arm (which
        would make the inverse kinematics ambiguous).
    """

    cylinders: ArmCylinders
    mounts: ArmMounts
    boom_pivot: tuple[float, float]
    boom_length: float
    arm_length: float
    tool_length: float

    def validate(self) -> None:
        _check_point("boom_pivot", self.boom_pivot)
        for name in ("boom_length", "arm_length", "tool_length"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0 [m], got {v}")
        for i, name in enumerate(ARM_CYLINDER_NAMES):
            a, b, _, _ = self.cylinder_triangle(i)
            if a <= 0 or b <= 0:
                raise ValueError(f"{name} cylinder: a pin coincides with the joint pivot")
            cyl = self.cylinders[i]
            lmin, lmax = cyl.retracted_length, cyl.retracted_length + cyl.stroke
            if not (abs(a - b) < lmin and lmax < a + b):
                raise ValueError(
                    f"{name} cylinder: pin-to-pin lengths [{lmin:.4f}, {lmax:.4f}] m must lie strictly inside "
                    f"(|a-b|, a+b) = ({abs(a - b):.4f}, {a + b:.4f}) m, else the moment arm vanishes in the stroke")
        lo, hi = self.joint_limits[1]
        k = math.ceil(lo / math.pi)
        if k * math.pi <= hi:
            raise ValueError(f"arm joint range [{lo:.4f}, {hi:.4f}] rad contains a straight or folded arm "
                             "(q2 = k*pi); the elbow branch would be ambiguous")

    def __post_init__(self):
        self.validate()

    @property
    def link_lengths(self) -> tuple[float, float, float]:
        """(boom_length, arm_length, tool_length) [m]."""
        return (self.boom_length, self.arm_length, self.tool_length)

    def _pivot_in_parent(self, i: int) -> tuple[float, float]:
        if i == 0:
            return (float(self.boom_pivot[0]), float(self.boom_pivot[1]))
        return ((self.boom_length, self.arm_length)[i - 1], 0.0)

    def cylinder_triangle(self, i: int) -> CylinderTriangle:
        """Law-of-cosines data of cylinder ``i`` (0 boom, 1 arm, 2 tilt); see :class:`CylinderTriangle`."""
        m = self.mounts[i]
        px, pz = self._pivot_in_parent(i)
        ux, uz = m.parent_pin[0] - px, m.parent_pin[1] - pz
        vx, vz = m.child_pin
        a, b = math.hypot(ux, uz), math.hypot(vx, vz)
        offset = math.atan2(vz, vx) - math.atan2(uz, ux)
        return CylinderTriangle(a, b, offset, 1.0 if m.extension_increases_angle else -1.0)

    @property
    def joint_limits(self) -> tuple[tuple[float, float], ...]:
        """Joint ranges ((lo, hi) for q1, q2, q3) [rad] spanned by the cylinder strokes.

        The cylinders are the mechanical end stops, so these are the joint limits. Each range's
        midpoint is wrapped into (-pi, pi].
        """
        out = []
        for i in range(3):
            a, b, off, s = self.cylinder_triangle(i)
            cyl = self.cylinders[i]
            qs = []
            for L in (cyl.retracted_length, cyl.retracted_length + cyl.stroke):
                c = max(-1.0, min(1.0, (a * a + b * b - L * L) / (2.0 * a * b)))
                qs.append(-off + s * math.acos(c))
            lo, hi = min(qs), max(qs)
            mid = 0.5 * (lo + hi)
            shift = math.remainder(mid, 2.0 * math.pi) - mid
            out.append((lo + shift, hi + shift))
        return tuple(out)


@dataclass(frozen=True)
class LinkSection:
    """Steel cross-section of a straight link (prismatic beam along the link's x-axis).

    width: out-of-plane size (along y) [m]; height: in-plane size across the link (along the link
    frame's second axis) [m]; wall: wall thickness of a hollow rectangular box [m], or None for a solid
    bar/plate. The beam runs from the link's proximal pivot to its distal point, so its centre of
    mass is at half the link length on the link axis.
    """

    width: float
    height: float
    wall: typing.Optional[float] = None

    def validate(self) -> None:
        if not (self.width > 0 and self.height > 0):
            raise ValueError(f"width and height must be > 0 [m], got {self.width}, {self.height}")
        if self.wall is not None and not (0 < self.wall < 0.5 * min(self.width, self.height)):
            raise ValueError(f"wall must be in (0, min(width, height)/2) [m] or null (solid), got {self.wall}")

    def __post_init__(self):
        self.validate()

    def _inner(self) -> tuple[float, float]:
        if self.wall is None:
            return 0.0, 0.0
        return self.width - 2.0 * self.wall, self.height - 2.0 * self.wall

    def area(self) -> float:
        """Cross-section area [m²] (outer rectangle minus the hollow)."""
        wi, hi = self._inner()
        return self.width * self.height - wi * hi

    def mass(self, length: float, density: float) -> float:
        """Mass [kg] of a beam of ``length`` [m] and material ``density`` [kg/m³]."""
        return density * length * self.area()

    def inertia(self, length: float, density: float) -> float:
        """In-plane moment of inertia about the centre of mass (axis along y) [kg m²].

        Exact for a hollow box with open ends: outer solid prism minus inner solid prism,
        each I = m (length² + height²) / 12.
        """
        wi, hi = self._inner()
        m_out = density * length * self.width * self.height
        m_in = density * length * wi * hi
        return (m_out * (length ** 2 + self.height ** 2) - m_in * (length ** 2 + hi ** 2)) / 12.0


@dataclass(frozen=True)
class ArmInertia:
    """Inertial data of the working arm: steel sections of the links and the payload.

    steel_density [kg/m³]; boom, arm, tool: :class:`LinkSection` of each link; payload_mass [kg] (a
    point mass) at payload_point (x, z) in the tool frame [m]; gravity [m/s²] (acts along -z).
    """

    steel_density: float
    boom: LinkSection
    arm: LinkSection
    tool: LinkSection
    payload_mass: float
    payload_point: tuple[float, float]
    gravity: float

    def validate(self) -> None:
        if not self.steel_density > 0:
            raise ValueError(f"steel_density must be > 0 [kg/m³], got {self.steel_density}")
        if not self.payload_mass >= 0:
            raise ValueError(f"payload_mass must be >= 0 [kg], got {self.payload_mass}")
        if not self.gravity >= 0:
            raise ValueError(f"gravity must be >= 0 [m/s²], got {self.gravity}")
        _check_point("payload_point", self.payload_point)

    def __post_init__(self):
        self.validate()


@dataclass(frozen=True)
class MachineBody:
    """The rest of the machine, for the static tipping moment about the front axle.

    chassis_mass [kg] at chassis_com (x, z) in base_link [m] (everything but the working arm links,
    the payload and the counterweight); counterweight_mass [kg] whose centre of mass is at
    counterweight_base (x, z) [m] when its cylinder is retracted and moves along the unit direction
    counterweight_direction (x, z) as the counterweight cylinder extends; counterweight_cylinder
    (its geometry); counterweight_position: rod extension at which it is held still [m].
    """

    chassis_mass: float
    chassis_com: tuple[float, float]
    counterweight_mass: float
    counterweight_base: tuple[float, float]
    counterweight_direction: tuple[float, float]
    counterweight_cylinder: CylinderGeometry
    counterweight_position: float

    def validate(self) -> None:
        if not (self.chassis_mass >= 0 and self.counterweight_mass >= 0):
            raise ValueError("chassis_mass and counterweight_mass must be >= 0 [kg]")
        for name in ("chassis_com", "counterweight_base", "counterweight_direction"):
            _check_point(name, getattr(self, name))
        n = math.hypot(*self.counterweight_direction)
        if abs(n - 1.0) > 1e-6:
            raise ValueError(f"counterweight_direction must be a unit vector, |d| = {n}")
        if not (0.0 <= self.counterweight_position <= self.counterweight_cylinder.stroke):
            raise ValueError(f"counterweight_position {self.counterweight_position} m outside "
                             f"[0, {self.counterweight_cylinder.stroke}]")

    def __post_init__(self):
        self.validate()

    def counterweight_com(self, position: typing.Optional[float] = None) -> tuple[float, float]:
        """Counterweight centre of mass (x, z) in base_link [m] at cylinder ``position`` [m]
        (default: the held position)."""
        x = self.counterweight_position if position is None else float(position)
        return (self.counterweight_base[0] + x * self.counterweight_direction[0],
                self.counterweight_base[1] + x * self.counterweight_direction[1])


@dataclass(frozen=True)
class ArmDescription:
    """Whole machine description for the working arm: geometry, inertial data, machine body."""

    geometry: ArmGeometry
    inertia: ArmInertia
    machine: MachineBody


def load_arm(path: typing.Union[str, Path]) -> ArmDescription:
    """Load an :class:`ArmDescription` from a machine YAML with sections ``geometry``, ``inertia``
    and ``machine`` (e.g. ``config/machine/wheel_loader_arm.yaml``).

    Raises
    ------
    ehm.config.ConfigError
        Missing file/section/key, unknown key, mistyped or out-of-range value (names the key).
    """
    from ehm import config  # local import: ehm.config is light, but keep geometry import-order free

    return arm_from_mapping(config.load_yaml(path), path)


def arm_from_mapping(data, where="the machine data") -> ArmDescription:
    """An :class:`ArmDescription` from a machine file's content (sections ``geometry``, ``inertia``,
    ``machine``); ``where`` names it in errors. ConfigError as :func:`load_arm`."""
    from ehm import config

    parts = {}
    for section, cls in (("geometry", ArmGeometry), ("inertia", ArmInertia), ("machine", MachineBody)):
        if section not in data:
            raise config.ConfigError(section, f"missing section in {where}")
        parts[section] = config.from_mapping(cls, data[section], section)
    return ArmDescription(**parts)
