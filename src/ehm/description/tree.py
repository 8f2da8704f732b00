"""The machine as a kinematic tree of links and joints: what its URDF says, /joint_states carries and
/tf, /tf_static publish (no ROS import).

Built from the machine YAML's :class:`~ehm.kinematics.ArmDescription` (the same data the kinematics and
the plant read):

- ``base_link`` (root, the machine frame) → ``chassis`` and ``counterweight`` (fixed; point masses as in
  the plant's tipping model, the counterweight at its held position);
- ``boom_joint`` → ``boom``, ``arm_joint`` → ``arm``, ``tilt_joint`` → ``tool`` (revolute, axis −y so a
  positive angle turns the link's x-axis towards +z, as ehm.kinematics measures q; limits = the strokes'
  images); ``tool_tip`` (the tool pose T) and ``payload`` fixed on the tool;
- per cylinder a barrel swinging about its parent pin (``<cyl>_cylinder_swing``, a passive continuous
  joint) and its rod sliding out of it (``<cyl>_cylinder``, prismatic, value = rod extension x [m],
  limits [0, stroke]); the rod's frame sits on the child pin — the closed loop of every cylinder is
  consistent because the joint values are computed from the same state.

Planar coordinates (x, z) of the machine YAML become (x, 0, z); the link frames have x along the link, y
out of the plane (the joint axes), z the in-plane normal. Inertias are those of the plant
(:class:`~ehm.plant.arm_dynamics.WorkingArmDynamics`): steel box links about their centres of mass (the
full 3-D tensor of the same hollow box, whose in-plane component is the plant's), the payload, chassis
and counterweight as point masses (zero inertia), the cylinders massless (the plant ignores their mass).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Optional

import numpy as np

from ehm.description import names as N
from ehm.kinematics import ARM_CYLINDER_NAMES, ArmDescription, ArmKinematics

#: Samples of a joint's range used to find the largest moment arm |dx/dq| before refining it with a
#: bounded scalar search (the moment arm is smooth and has at most one interior maximum per stroke).
MOMENT_ARM_SAMPLES = 201
#: The joint axis of the arm's revolute joints and of the cylinder swings in their link frames.
PLANAR_AXIS = (0.0, -1.0, 0.0)


# ------------------------------------------------------------------------------------- data classes
@dataclass(frozen=True)
class Inertial:
    """Mass [kg], centre of mass (x, y, z) in the link frame [m], inertia tensor about it [kg m²]."""

    mass: float
    com: tuple[float, float, float]
    ixx: float = 0.0
    iyy: float = 0.0
    izz: float = 0.0
    ixy: float = 0.0
    ixz: float = 0.0
    iyz: float = 0.0


@dataclass(frozen=True)
class Visual:
    """A shape of a link: ``box`` size (lx, ly, lz), ``cylinder`` (radius, length) along its z-axis,
    ``sphere`` (radius,) [m]; placed at xyz [m], rpy [rad] in the link frame; material name."""

    shape: Literal["box", "cylinder", "sphere"]
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    material: str = "steel"


@dataclass(frozen=True)
class Link:
    name: str
    inertial: Optional[Inertial] = None
    visuals: tuple[Visual, ...] = ()


@dataclass(frozen=True)
class Joint:
    """A joint as in URDF: origin (xyz [m], rpy [rad]) of the child frame in the parent's at value 0,
    axis in the child frame, limits (lower/upper [rad or m], effort [N m or N], velocity [rad/s or m/s])."""

    name: str
    type: Literal["revolute", "continuous", "prismatic", "fixed"]
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    lower: Optional[float] = None
    upper: Optional[float] = None
    effort: Optional[float] = None
    velocity: Optional[float] = None

    @property
    def movable(self) -> bool:
        return self.type != "fixed"


@dataclass(frozen=True)
class CylinderRatings:
    """Per cylinder (signal order): the largest force it can exert [N] and the speed it can always reach
    in both directions [m/s]; they give the URDF's effort and velocity limits."""

    force: tuple[float, ...]
    velocity: tuple[float, ...]

    @classmethod
    def from_hydraulics(cls, hydraulics, cylinders) -> "CylinderRatings":
        """From the load-sensing circuit (:class:`~ehm.plant.load_sensing.LoadSensingParams`): force =
        relief pressure (pump cut-off if the reliefs are not modelled) × head area; velocity = the slower
        of the compensated full-spool flows over their areas, min(Q_head/A_head, Q_rod/A_rod)."""
        pl = hydraulics.pressure_limits
        p_max = pl.relief_pressure if pl.enabled else hydraulics.pump.max_pressure
        sections = {s.name: s for s in hydraulics.sections}
        force, vel = [], []
        for name, cyl in zip(ARM_CYLINDER_NAMES, cylinders):
            s = sections[name]
            force.append(p_max * cyl.head_area)
            vel.append(min(s.nominal_flow_head / cyl.head_area, s.nominal_flow_rod / cyl.rod_area))
        return cls(tuple(force), tuple(vel))

    def with_planner_velocity(self, planner) -> "CylinderRatings":
        """The same forces, velocities from the planner's bounds min(|v_min|, v_max) (what a goal may ask)."""
        return CylinderRatings(self.force, tuple(min(-lo, hi) for lo, hi in zip(planner.v_min, planner.v_max)))


@dataclass(frozen=True)
class FrameTransform:
    """Pose of ``child`` in ``parent``: translation (x, y, z) [m], rotation quaternion (x, y, z, w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


@dataclass(frozen=True)
class JointStateData:
    """sensor_msgs/JointState content: names, positions [rad | m], velocities [rad/s | m/s], efforts
    [N m | N] (empty when no forces were given)."""

    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


# ------------------------------------------------------------------------------------------ geometry
def rotation(axis, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) of ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) as a rotation matrix: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    return rotation((0, 0, 1), y) @ rotation((0, 1, 0), p) @ rotation((1, 0, 0), r)


def quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (m[j, i] + m[i, j]) / s
        v[k] = (m[k, i] + m[i, k]) / s
        q = (v[0], v[1], v[2], (m[k, j] - m[j, k]) / s)
    if q[3] < 0.0:
        q = tuple(-c for c in q)
    n = math.sqrt(sum(c * c for c in q))
    return tuple(float(c / n) for c in q)


def joint_matrix(joint: Joint, value: float = 0.0) -> np.ndarray:
    """Homogeneous transform (4, 4) of ``joint``'s child frame in its parent at ``value``."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(joint.rpy)
    T[:3, 3] = joint.xyz
    M = np.eye(4)
    if joint.type in ("revolute", "continuous"):
        M[:3, :3] = rotation(joint.axis, value)
    elif joint.type == "prismatic":
        M[:3, 3] = np.asarray(joint.axis, dtype=float) * value
    return T @ M


def _xz(p) -> tuple[float, float, float]:
    return (float(p[0]), 0.0, float(p[1]))


def _box_inertia(mass_out: float, mass_in: float, dims_out, dims_in) -> tuple[float, float, float]:
    """(ixx, iyy, izz) about the centre of a box of outer dims (lx, ly, lz) minus an inner box (open ends)."""
    def prism(m, d):
        lx, ly, lz = d
        return np.array([m * (ly * ly + lz * lz), m * (lx * lx + lz * lz), m * (lx * lx + ly * ly)]) / 12.0

    return tuple(float(v) for v in prism(mass_out, dims_out) - prism(mass_in, dims_in))


# --------------------------------------------------------------------------------------------- model
@dataclass(frozen=True)
class VisualParams:
    """How the machine is drawn (``config/description/visual.yaml``): material colours (r, g, b, a in
    [0, 1]) by name, the payload sphere's radius [m]."""

    materials: dict[str, tuple[float, float, float, float]]
    payload_radius: float

    def validate(self) -> None:
        for name in ("steel", "barrel", "rod", "payload"):
            if name not in self.materials:
                raise ValueError(f"materials needs '{name}'")
        for name, rgba in self.materials.items():
            if len(rgba) != 4 or not all(0.0 <= c <= 1.0 for c in rgba):
                raise ValueError(f"materials.{name} must be 4 numbers in [0, 1] (r, g, b, a), got {rgba}")
        if not self.payload_radius > 0:
            raise ValueError(f"payload_radius must be > 0 [m], got {self.payload_radius}")

    def __post_init__(self):
        self.validate()


class MachineTree:
    """Links and joints of the machine, its joint states and frame transforms.

    Parameters
    ----------
    description : ArmDescription
        The machine YAML (``load_arm("config/machine/wheel_loader_arm.yaml")``).
    ratings : CylinderRatings
        Force and speed of each cylinder (URDF effort/velocity limits).
    visual : VisualParams
    """

    def __init__(self, description: ArmDescription, ratings: CylinderRatings, visual: VisualParams):
        from ehm.plant.arm_dynamics import WorkingArmDynamics   # the plant's inertias, computed once

        self.description = description
        self.ratings = ratings
        self.visual = visual
        geo = description.geometry
        self.kinematics = ArmKinematics(geo)
        self.dynamics = WorkingArmDynamics(description)
        self.cylinder_names = ARM_CYLINDER_NAMES
        self._parent_links = (N.BASE_FRAME,) + N.ARM_LINK_NAMES[:2]
        links, joints = [Link(N.BASE_FRAME)], []
        links.append(Link("chassis", Inertial(description.machine.chassis_mass,
                                              _xz(description.machine.chassis_com))))
        joints.append(Joint("chassis_joint", "fixed", N.BASE_FRAME, "chassis", (0.0, 0.0, 0.0)))
        links.append(Link("counterweight", Inertial(description.machine.counterweight_mass, (0.0, 0.0, 0.0))))
        joints.append(Joint("counterweight_joint", "fixed", N.BASE_FRAME, "counterweight",
                            _xz(description.machine.counterweight_com())))
        self._add_arm(links, joints)
        self._add_cylinders(links, joints)
        self.links = tuple(links)
        self.joints = tuple(joints)
        self.movable_joints = tuple(j for j in self.joints if j.movable)
        self._by_child = {j.child: j for j in self.joints}
        self.total_mass = sum(lk.inertial.mass for lk in self.links if lk.inertial is not None)

    # ---------------------------------------------------------------------------------- build
    def _max_moment_arm(self, i: int) -> float:
        from scipy.optimize import minimize_scalar

        lo, hi = self.kinematics.joint_limits[i]
        qs = np.linspace(lo, hi, MOMENT_ARM_SAMPLES)
        arms = np.abs([self.kinematics.transmission(i, float(q)) for q in qs])
        k = int(np.argmax(arms))
        a, b = qs[max(k - 1, 0)], qs[min(k + 1, len(qs) - 1)]
        res = minimize_scalar(lambda q: -abs(self.kinematics.transmission(i, q)), bounds=(a, b), method="bounded",
                              options={"xatol": 1e-12})
        return float(max(arms[k], -res.fun))

    def _add_arm(self, links, joints) -> None:
        geo, ine = self.description.geometry, self.description.inertia
        rho = ine.steel_density
        lengths = geo.link_lengths
        origins = (_xz(geo.boom_pivot), (lengths[0], 0.0, 0.0), (lengths[1], 0.0, 0.0))
        limits = self.kinematics.joint_limits
        for i, (jname, lname, sec) in enumerate(zip(N.ARM_JOINT_NAMES, N.ARM_LINK_NAMES, (ine.boom, ine.arm, ine.tool))):
            L = lengths[i]
            body = self.dynamics.link_bodies[i]
            wi, hi = (sec.width - 2 * sec.wall, sec.height - 2 * sec.wall) if sec.wall is not None else (0.0, 0.0)
            m_out = rho * L * sec.width * sec.height
            ixx, iyy, izz = _box_inertia(m_out, rho * L * wi * hi, (L, sec.width, sec.height), (L, wi, hi))
            inertial = Inertial(body.mass, _xz(body.com), ixx, iyy, izz)
            links.append(Link(lname, inertial, (Visual("box", (L, sec.width, sec.height), (0.5 * L, 0.0, 0.0)),)))
            arm = self._max_moment_arm(i)
            joints.append(Joint(jname, "revolute", self._parent_links[i], lname, origins[i], axis=PLANAR_AXIS,
                                lower=float(limits[i, 0]), upper=float(limits[i, 1]),
                                effort=self.ratings.force[i] * arm, velocity=self.ratings.velocity[i] / arm))
        links.append(Link(N.TOOL_TIP_FRAME))
        joints.append(Joint("tool_tip_joint", "fixed", N.ARM_LINK_NAMES[2], N.TOOL_TIP_FRAME, (lengths[2], 0.0, 0.0)))
        r = self.visual.payload_radius
        links.append(Link(N.PAYLOAD_FRAME, Inertial(ine.payload_mass, (0.0, 0.0, 0.0)),
                          (Visual("sphere", (r,), material="payload"),)))
        joints.append(Joint("payload_joint", "fixed", N.ARM_LINK_NAMES[2], N.PAYLOAD_FRAME, _xz(ine.payload_point)))

    def _add_cylinders(self, links, joints) -> None:
        geo = self.description.geometry
        along_x = (0.0, 0.5 * math.pi, 0.0)   # a URDF cylinder lies along z: turn it onto the link's x-axis
        for i, cname in enumerate(self.cylinder_names):
            cyl, mount = geo.cylinders[i], geo.mounts[i]
            barrel, rod = N.cylinder_links(cname)
            L0, stroke = cyl.retracted_length, cyl.stroke
            links.append(Link(barrel, None, (Visual("cylinder", (0.5 * cyl.bore, L0), (0.5 * L0, 0.0, 0.0), along_x,
                                                    "barrel"),)))
            links.append(Link(rod, None, (Visual("cylinder", (0.5 * cyl.rod, stroke), (-0.5 * stroke, 0.0, 0.0),
                                                 along_x, "rod"),)))
            joints.append(Joint(N.cylinder_swing_joint(cname), "continuous", self._parent_links[i], barrel,
                                _xz(mount.parent_pin), axis=PLANAR_AXIS))
            joints.append(Joint(N.cylinder_joint(cname), "prismatic", barrel, rod, (L0, 0.0, 0.0), axis=(1.0, 0.0, 0.0),
                                lower=0.0, upper=stroke, effort=self.ratings.force[i],
                                velocity=self.ratings.velocity[i]))

    # ------------------------------------------------------------------------------ state maps
    def _swing(self, i: int, q: float, qd: float) -> tuple[float, float]:
        """Angle [rad] (towards +z from the parent's x-axis) and rate [rad/s] of cylinder i's barrel."""
        geo = self.description.geometry
        m = geo.mounts[i]
        piv = (geo.boom_pivot if i == 0 else ((geo.boom_length, geo.arm_length)[i - 1], 0.0))
        c, s = math.cos(q), math.sin(q)
        bx, bz = m.child_pin
        cx, cz = piv[0] + c * bx - s * bz, piv[1] + s * bx + c * bz       # child pin in the parent frame
        dx, dz = cx - m.parent_pin[0], cz - m.parent_pin[1]
        dcx, dcz = -s * bx - c * bz, c * bx - s * bz                     # d(child pin)/dq
        return math.atan2(dz, dx), (dx * dcz - dz * dcx) / (dx * dx + dz * dz) * qd

    def joint_values(self, x_cyl, xd_cyl=None, force=None) -> JointStateData:
        """The state of every movable joint from the cylinder state.

        x_cyl (3,) rod extensions [m]; xd_cyl (3,) [m/s] (default 0); force (3,) cylinder forces [N]
        (optional: then efforts are the joint torques (dx/dq)·F [N m] and the forces, 0 for the passive
        swings). Order: :attr:`movable_joints`.
        """
        k = self.kinematics
        x = np.asarray(x_cyl, dtype=float)
        xd = np.zeros(3) if xd_cyl is None else np.asarray(xd_cyl, dtype=float)
        q = k.joint_angles(x)
        J = k.joint_jacobian(q)
        qd = xd / J
        pos, vel, eff = {}, {}, {}
        F = None if force is None else np.asarray(force, dtype=float)
        for i, cname in enumerate(self.cylinder_names):
            jn = N.ARM_JOINT_NAMES[i]
            pos[jn], vel[jn] = float(q[i]), float(qd[i])
            sw, swd = self._swing(i, float(q[i]), float(qd[i]))
            pos[N.cylinder_swing_joint(cname)], vel[N.cylinder_swing_joint(cname)] = sw, swd
            pos[N.cylinder_joint(cname)], vel[N.cylinder_joint(cname)] = float(x[i]), float(xd[i])
            if F is not None:
                eff[jn], eff[N.cylinder_swing_joint(cname)], eff[N.cylinder_joint(cname)] = \
                    float(J[i] * F[i]), 0.0, float(F[i])
        names = tuple(j.name for j in self.movable_joints)
        return JointStateData(names, tuple(pos[n] for n in names), tuple(vel[n] for n in names),
                              tuple(eff[n] for n in names) if F is not None else ())

    def transforms(self, x_cyl) -> list[FrameTransform]:
        """/tf: the transform of every movable joint (parent link → child link) at the cylinder positions."""
        js = self.joint_values(x_cyl)
        values = dict(zip(js.name, js.position))
        return [self._transform(j, values[j.name]) for j in self.movable_joints]

    def static_transforms(self) -> list[FrameTransform]:
        """/tf_static: the transform of every fixed joint."""
        return [self._transform(j, 0.0) for j in self.joints if not j.movable]

    @staticmethod
    def _transform(joint: Joint, value: float) -> FrameTransform:
        T = joint_matrix(joint, value)
        return FrameTransform(joint.parent, joint.child, tuple(float(v) for v in T[:3, 3]), quaternion(T[:3, :3]))

    def link_poses(self, x_cyl) -> dict[str, np.ndarray]:
        """Pose (4, 4) of every link in base_link at the cylinder positions."""
        js = self.joint_values(x_cyl)
        values = dict(zip(js.name, js.position))
        poses = {N.BASE_FRAME: np.eye(4)}

        def pose(link):
            if link not in poses:
                j = self._by_child[link]
                poses[link] = pose(j.parent) @ joint_matrix(j, values.get(j.name, 0.0))
            return poses[link]

        for lk in self.links:
            pose(lk.name)
        return poses


def load_tree(machine, hydraulics, visual, planner=None) -> MachineTree:
    """The tree of a machine YAML (``config/machine/wheel_loader_arm.yaml``), its hydraulics YAML (the
    cylinder ratings) and ``config/description/visual.yaml`` (section ``visual``); with ``planner`` (an
    object with v_min/v_max, e.g. a scenario's planner section) the velocity limits are the planner's.

    Raises
    ------
    ehm.config.ConfigError
        Missing or invalid files/keys (named).
    """
    from ehm.config import load
    from ehm.kinematics import load_arm
    from ehm.plant.load_sensing import LoadSensingParams

    desc = load_arm(machine)
    ratings = CylinderRatings.from_hydraulics(load(LoadSensingParams, hydraulics, "hydraulics"),
                                              desc.geometry.cylinders)
    if planner is not None:
        ratings = ratings.with_planner_velocity(planner)
    return MachineTree(desc, ratings, load(VisualParams, visual, "visual"))
