"""The machine as ROS tools draw it (ehm.description): the generated URDF parsed by ROS's parser
(urdf_parser_py) and checked against the kinematics and the plant; joint states, /tf transforms, markers."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from urdf_parser_py.urdf import URDF

from ehm.config import CONFIG_DIR, load
from ehm.description import names as N
from ehm.description.markers import MachineMarkers, MarkerParams, ToolPath, tipping_state
from ehm.description.tree import load_tree
from ehm.description.urdf import to_urdf
from ehm.plant import LoadSensingParams
from ehm.sim.scenario import load_runs

REPO = Path(__file__).resolve().parents[2]
MACHINE = CONFIG_DIR / "machine" / "wheel_loader_arm.yaml"
HYDRAULICS = CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml"
VISUAL = CONFIG_DIR / "description" / "visual.yaml"


@pytest.fixture(scope="module")
def tree():
    return load_tree(MACHINE, HYDRAULICS, VISUAL)


@pytest.fixture(scope="module")
def robot(tree):
    return URDF.from_xml_string(to_urdf(tree, "wheel_loader_arm", "test"))


def random_strokes(tree, n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 1.0, (n, 3)) * tree.kinematics.stroke


def urdf_fk(robot, values: dict) -> dict:
    """Link poses (4, 4) in the root from the *parsed* URDF: origin (xyz, rpy as fixed-axis xyz Euler) then
    the joint's motion about/along its axis; written with scipy, independent of ehm.description.tree."""
    joints = {j.child: j for j in robot.joints}
    poses = {robot.get_root(): np.eye(4)}

    def pose(link):
        if link in poses:
            return poses[link]
        j = joints[link]
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", j.origin.rpy).as_matrix()
        T[:3, 3] = j.origin.xyz
        M = np.eye(4)
        v = values.get(j.name, 0.0)
        if j.type in ("revolute", "continuous"):
            M[:3, :3] = Rotation.from_rotvec(np.asarray(j.axis) * v).as_matrix()
        elif j.type == "prismatic":
            M[:3, 3] = np.asarray(j.axis) * v
        poses[link] = pose(j.parent) @ T @ M
        return poses[link]

    for lk in robot.links:
        pose(lk.name)
    return poses


# ------------------------------------------------------------------------------------- the URDF itself
def test_urdf_parses_as_one_tree_with_the_expected_joints(robot, tree):
    assert robot.name == "wheel_loader_arm" and robot.get_root() == N.BASE_FRAME
    names = {j.name: j for j in robot.joints}
    for jn, cyl in zip(N.ARM_JOINT_NAMES, ("boom", "arm", "tilt")):
        assert names[jn].type == "revolute"
        assert names[N.cylinder_joint(cyl)].type == "prismatic"
        assert names[N.cylinder_swing_joint(cyl)].type == "continuous"
    assert {lk.name for lk in robot.links} == {lk.name for lk in tree.links}
    assert len(robot.joints) == len(robot.links) - 1          # a tree: every link but the root has one parent
    children = [j.child for j in robot.joints]
    assert len(set(children)) == len(children)
    for mat in robot.materials:
        assert len(mat.color.rgba) == 4


def test_urdf_limits_are_the_strokes_and_the_hydraulics(robot, tree):
    k = tree.kinematics
    hyd = load(LoadSensingParams, HYDRAULICS, "hydraulics")
    cyls = tree.description.geometry.cylinders
    byname = {j.name: j for j in robot.joints}
    for i, (jn, cname) in enumerate(zip(N.ARM_JOINT_NAMES, ("boom", "arm", "tilt"))):
        j = byname[jn]
        assert (j.limit.lower, j.limit.upper) == tuple(k.joint_limits[i])
        # the stroke ends are the joint limits: x(q_lo), x(q_hi) are 0 and the stroke
        ends = sorted(k.cylinder_position(i, q) for q in k.joint_limits[i])
        np.testing.assert_allclose(ends, [0.0, cyls[i].stroke], atol=1e-9)
        arm = max(abs(k.transmission(i, q)) for q in np.linspace(*k.joint_limits[i], 20001))
        force = hyd.pressure_limits.relief_pressure * cyls[i].head_area
        sec = hyd.sections[i]
        speed = min(sec.nominal_flow_head / cyls[i].head_area, sec.nominal_flow_rod / cyls[i].rod_area)
        assert j.limit.effort == pytest.approx(force * arm, rel=1e-8)
        assert j.limit.velocity == pytest.approx(speed / arm, rel=1e-8)
        p = byname[N.cylinder_joint(cname)]
        assert (p.limit.lower, p.limit.upper) == (0.0, cyls[i].stroke)
        assert p.limit.effort == pytest.approx(force) and p.limit.velocity == pytest.approx(speed)


def test_velocity_limits_from_the_planner(tree):
    planner = load_runs(CONFIG_DIR / "scenarios" / "arm_square.yaml")["C1"].planner
    t2 = load_tree(MACHINE, HYDRAULICS, VISUAL, planner)
    for i, j in enumerate(t2.joints[j_i] for j_i in range(len(t2.joints)) if t2.joints[j_i].name in N.ARM_JOINT_NAMES):
        ref = next(r for r in tree.joints if r.name == j.name)
        v = min(-planner.v_min[i], planner.v_max[i])
        assert j.velocity == pytest.approx(ref.velocity * v / tree.ratings.velocity[i], rel=1e-12)


def test_fk_through_the_urdf_equals_the_kinematics(robot, tree):
    """At random cylinder positions, the parsed URDF's chain puts the arm pin, tool pin and tool tip where
    ehm.kinematics puts them, with the tool pitch of its forward kinematics."""
    k = tree.kinematics
    for x in random_strokes(tree, 50):
        js = tree.joint_values(x)
        poses = urdf_fk(robot, dict(zip(js.name, js.position)))
        q = k.joint_angles(x)
        pts = k.link_points(q)
        for link, p in zip(("boom", "arm", "tool", N.TOOL_TIP_FRAME), pts):
            np.testing.assert_allclose(poses[link][[0, 2], 3], p, atol=1e-12)
            assert poses[link][1, 3] == pytest.approx(0.0, abs=1e-15)
        tip = k.forward(x)
        R = poses[N.TOOL_TIP_FRAME][:3, :3]
        # pitch about +y: the tool's x-axis is (cos p, 0, -sin p)
        assert math.atan2(-R[2, 0], R[0, 0]) == pytest.approx(math.remainder(tip.pitch, 2 * math.pi), abs=1e-12)
        np.testing.assert_allclose(R[:, 1], [0, 1, 0], atol=1e-12)


def test_cylinders_close_their_loops(robot, tree):
    """Each cylinder's barrel starts at its parent pin, its rod frame sits on the child pin of the child
    body (the loop closes), and the prismatic value is the rod extension."""
    geo = tree.description.geometry
    parents = (N.BASE_FRAME, "boom", "arm")
    children = ("boom", "arm", "tool")
    for x in random_strokes(tree, 30, seed=1):
        js = tree.joint_values(x)
        values = dict(zip(js.name, js.position))
        poses = urdf_fk(robot, values)
        for i, cname in enumerate(("boom", "arm", "tilt")):
            barrel, rod = N.cylinder_links(cname)
            m = geo.mounts[i]
            pp = poses[parents[i]] @ [m.parent_pin[0], 0, m.parent_pin[1], 1]
            cp = poses[children[i]] @ [m.child_pin[0], 0, m.child_pin[1], 1]
            np.testing.assert_allclose(poses[barrel][:3, 3], pp[:3], atol=1e-12)
            np.testing.assert_allclose(poses[rod][:3, 3], cp[:3], atol=1e-12)
            assert values[N.cylinder_joint(cname)] == x[i]
            length = np.linalg.norm(cp[:3] - pp[:3])
            assert length == pytest.approx(geo.cylinders[i].retracted_length + x[i], abs=1e-12)


def test_inertias_are_the_plants(robot, tree):
    """Boom and arm: the plant's link bodies; tool + payload together: the plant's composite tool body
    (parallel-axis theorem); the machine's total mass; every tensor physically valid."""
    dyn = tree.dynamics
    links = {lk.name: lk for lk in robot.links}
    for i, name in enumerate(("boom", "arm")):
        ine = links[name].inertial
        body = dyn.link_bodies[i]
        assert ine.mass == pytest.approx(body.mass, rel=1e-15)
        np.testing.assert_allclose(ine.origin.xyz, [body.com[0], 0, body.com[1]])
        assert ine.inertia.iyy == pytest.approx(body.inertia, rel=1e-12)
    tool, pay = links["tool"].inertial, links[N.PAYLOAD_FRAME].inertial
    ppt = tree.description.inertia.payload_point
    m = tool.mass + pay.mass
    cx = (tool.mass * tool.origin.xyz[0] + pay.mass * ppt[0]) / m
    cz = (tool.mass * tool.origin.xyz[2] + pay.mass * ppt[1]) / m
    iyy = (tool.inertia.iyy + tool.mass * ((tool.origin.xyz[0] - cx) ** 2 + (tool.origin.xyz[2] - cz) ** 2)
           + pay.mass * ((ppt[0] - cx) ** 2 + (ppt[1] - cz) ** 2))
    b = dyn.bodies[2]
    assert (m, cx, cz) == pytest.approx((b.mass, b.com[0], b.com[1]), rel=1e-12)
    assert iyy == pytest.approx(b.inertia, rel=1e-12)
    mach = tree.description.machine
    total = sum(lk.inertial.mass for lk in robot.links if lk.inertial is not None)
    assert total == pytest.approx(dyn.arm_mass + mach.chassis_mass + mach.counterweight_mass, rel=1e-14)
    for lk in robot.links:
        if lk.inertial is not None:
            i = lk.inertial.inertia
            assert i.ixx + i.iyy >= i.izz - 1e-12 and i.iyy + i.izz >= i.ixx - 1e-12 and i.ixx + i.izz >= i.iyy - 1e-12


# ----------------------------------------------------------------------------- joint states and /tf
def test_joint_velocities_are_the_derivatives_of_the_positions(tree):
    """Every joint's velocity (revolute q̇ = ẋ/(dx/dq), passive swing rates, rod speeds) equals the finite
    difference of its position along the motion x + ẋ·t."""
    h = 1e-7
    rng = np.random.default_rng(4)
    for x in random_strokes(tree, 20, seed=2) * 0.9 + 0.05 * tree.kinematics.stroke:
        xd = rng.uniform(-0.1, 0.1, 3)
        js = tree.joint_values(x, xd)
        p1, p0 = tree.joint_values(x + h * xd), tree.joint_values(x - h * xd)
        fd = (np.array(p1.position) - np.array(p0.position)) / (2 * h)
        np.testing.assert_allclose(js.velocity, fd, atol=1e-7)


def test_efforts_are_the_joint_torques(tree):
    x = 0.5 * tree.kinematics.stroke
    F = np.array([2.0e4, -5.0e3, 1.0e3])
    js = tree.joint_values(x, None, F)
    eff = dict(zip(js.name, js.effort))
    J = tree.kinematics.joint_jacobian(tree.kinematics.joint_angles(x))
    for i, (jn, cname) in enumerate(zip(N.ARM_JOINT_NAMES, ("boom", "arm", "tilt"))):
        assert eff[jn] == pytest.approx(J[i] * F[i], rel=1e-14)
        assert eff[N.cylinder_joint(cname)] == F[i] and eff[N.cylinder_swing_joint(cname)] == 0.0
    assert tree.joint_values(x).effort == ()


def test_tf_transforms_compose_to_the_link_poses(tree):
    """The /tf (movable) and /tf_static (fixed) transforms, composed from base_link, give every link's pose;
    their quaternions are unit and match the rotations."""
    x = random_strokes(tree, 1, seed=3)[0]
    poses = tree.link_poses(x)
    tfs = tree.transforms(x) + tree.static_transforms()
    assert {t.child for t in tfs} == {lk.name for lk in tree.links} - {N.BASE_FRAME}
    assert {t.child for t in tree.static_transforms()} == {"chassis", "counterweight", N.TOOL_TIP_FRAME,
                                                           N.PAYLOAD_FRAME}
    by_child = {t.child: t for t in tfs}

    def compose(link):
        if link == N.BASE_FRAME:
            return np.eye(4)
        t = by_child[link]
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(t.rotation).as_matrix()
        T[:3, 3] = t.translation
        return compose(t.parent) @ T

    for lk in tree.links:
        np.testing.assert_allclose(compose(lk.name), poses[lk.name], atol=1e-12)
    for t in tfs:
        assert np.linalg.norm(t.rotation) == pytest.approx(1.0, abs=1e-15) and t.rotation[3] >= 0


# ------------------------------------------------------------------------------------------ markers
@pytest.fixture(scope="module")
def marker_params():
    return load(MarkerParams, VISUAL, "markers")


def test_cylinder_markers_lie_between_the_pins(tree, marker_params):
    mm = MachineMarkers(tree, marker_params)
    x = 0.5 * tree.kinematics.stroke
    poses = tree.link_poses(x)
    cyl = {(m.ns, m.id): m for m in mm.markers(x)}
    geo = tree.description.geometry
    for i, cname in enumerate(("boom", "arm", "tilt")):
        barrel, rod = N.cylinder_links(cname)
        pa, pb = poses[barrel][:3, 3], poses[rod][:3, 3]
        u = (pb - pa) / np.linalg.norm(pb - pa)
        for k, (start, end, dia) in enumerate(((pa, pa + geo.cylinders[i].retracted_length * u, geo.cylinders[i].bore),
                                                (pb - geo.cylinders[i].stroke * u, pb, geo.cylinders[i].rod))):
            m = cyl[("cylinders", 2 * i + k)]
            assert m.type == "cylinder" and m.frame_id == N.BASE_FRAME
            np.testing.assert_allclose(m.position, 0.5 * (start + end), atol=1e-12)
            z = Rotation.from_quat(m.orientation).as_matrix()[:, 2]
            np.testing.assert_allclose(z, u, atol=1e-12)
            assert m.scale == pytest.approx((dia, dia, np.linalg.norm(end - start)))
            assert m.color != marker_params.end_stop_colour
    x_end = np.array([0.0, 0.2, tree.kinematics.stroke[2]])
    ms = {(m.ns, m.id): m for m in mm.markers(x_end)}
    assert ms[("cylinders", 0)].color == marker_params.end_stop_colour
    assert ms[("cylinders", 2)].color != marker_params.end_stop_colour
    assert ms[("cylinders", 5)].color == marker_params.end_stop_colour


def test_tipping_state_is_the_centre_of_mass_against_the_front_axle(tree, marker_params):
    """The static tipping moment of the plant's model, classified: the effective centre of mass equals the
    machine's centre of mass computed from the bodies (oracle), and the state follows the margin."""
    dyn = tree.dynamics
    mach = tree.description.machine
    mm = MachineMarkers(tree, marker_params)
    for x in random_strokes(tree, 10, seed=5):
        q = tree.kinematics.joint_angles(x)
        com = dyn.com_positions(q)
        masses = [b.mass for b in dyn.bodies] + [mach.chassis_mass, mach.counterweight_mass]
        xs = list(com[:, 0]) + [mach.chassis_com[0], mach.counterweight_com()[0]]
        xc = sum(m * v for m, v in zip(masses, xs)) / sum(masses)
        st = mm.state(x)
        assert st.centre_x == pytest.approx(xc, abs=1e-12)
        tip = [m for m in mm.markers(x) if m.ns == "tipping"]
        assert tip[0].position[0] == pytest.approx(xc, abs=1e-12)
        assert st.state in tip[2].text
    g, m = 9.81, tree.total_mass
    assert tipping_state(-0.5 * m * g, m, g, 0.1).state == "stable"
    assert tipping_state(-0.05 * m * g, m, g, 0.1).state == "warning"
    assert tipping_state(0.0, m, g, 0.1).state == "tipping"
    assert tipping_state(0.2 * m * g, m, g, 0.1).margin == pytest.approx(-0.2)
    with pytest.raises(ValueError):
        tipping_state(math.nan, m, g, 0.1)


def test_tool_path_keeps_spaced_recent_points():
    p = ToolPath(capacity=3, spacing=0.01)
    assert p.add(0.0, 0.0) and not p.add(0.005, 0.0) and p.add(0.011, 0.0)
    assert not p.add(math.nan, 0.0)
    p.add(0.03, 0.0)
    p.add(0.05, 0.0)
    assert p.points == ((0.011, 0.0, 0.0), (0.03, 0.0, 0.0), (0.05, 0.0, 0.0))


# -------------------------------------------------------------------------------------------- script
def test_urdf_script_writes_a_parsable_file(tmp_path):
    out = tmp_path / "arm.urdf"
    py = str(REPO / ".venv" / "bin" / "python") if (REPO / ".venv").exists() else sys.executable
    p = subprocess.run([py, str(REPO / "scripts" / "urdf.py"), "-o", str(out), "--scenario",
                        str(CONFIG_DIR / "scenarios" / "arm_square.yaml")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    robot = URDF.from_xml_string(out.read_text())
    assert "arm_square.yaml" in out.read_text() and len(robot.joints) == 13
    p = subprocess.run([py, str(REPO / "scripts" / "urdf.py"), "--machine", str(tmp_path / "missing.yaml")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "config file not found" in p.stderr
