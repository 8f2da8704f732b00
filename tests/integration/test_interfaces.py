"""The interfaces of issue 17 as built by scripts/setup.sh: the FollowJointTrajectory action and
JointTolerance (ehm_msgs), tf2_msgs; rclpy's generated classes and rosbags' parse of the same text agree,
tf2_msgs is the type ROS tools expect, and the plain data of ehm.description fills the messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ehm.command.trajectory_goal import ErrorCode
from ehm.config import CONFIG_DIR, load

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
ACTION = REPO / "msgs" / "ehm_msgs" / "action" / "FollowJointTrajectory.action"


def _sections():
    return ACTION.read_text().split("\n---\n")


def test_action_constants_parse_identically_in_rclpy_and_rosbags():
    """Result constants: rosbags reads the .action's result section with the same names, types and values
    as rclpy's generated class has (no comment after a value leaks into it), and they are ErrorCode."""
    from ehm_msgs.action import FollowJointTrajectory

    parts = dict(zip(("Goal", "Result", "Feedback"), _sections()))
    for part, text in parts.items():
        name = f"ehm_msgs/action/FollowJointTrajectory_{part}"
        consts, fields = get_types_from_msg(text, name)[name]
        cls = getattr(FollowJointTrajectory, part)
        for cname, ctype, value in consts:
            assert getattr(cls, cname) == value and type(getattr(cls, cname)) is type(value), (cname, value)
        assert [f[0] for f in fields] == list(cls.get_fields_and_field_types()), part
    consts = {c: v for c, _, v in get_types_from_msg(parts["Result"], "x/msg/R")["x/msg/R"][0]}
    assert consts == {c.name: int(c) for c in ErrorCode}


def test_joint_tolerance_fields():
    from ehm_msgs.msg import JointTolerance

    text = (REPO / "msgs" / "ehm_msgs" / "msg" / "JointTolerance.msg").read_text()
    _, fields = get_types_from_msg(text, "ehm_msgs/msg/JointTolerance")["ehm_msgs/msg/JointTolerance"]
    assert [f[0] for f in fields] == list(JointTolerance.get_fields_and_field_types()) == [
        "name", "position", "velocity", "acceleration"]


def test_tf2_msgs_is_the_jazzy_type():
    """Our tf2_msgs build has the RIHS01 type hash of the published tf2_msgs (as rosbags' Jazzy store has
    it), so RViz/Foxglove/tf2 accept it; TF2Error's constants match."""
    import json

    from tf2_msgs.msg import TF2Error

    store = get_typestore(Stores.ROS2_JAZZY)
    prefix = Path(__import__("tf2_msgs").__file__).resolve().parents[4]
    for name in ("TFMessage", "TF2Error"):
        desc = json.loads((prefix / "share" / "tf2_msgs" / "msg" / f"{name}.json").read_text())
        ours = next(h["hash_string"] for h in desc["type_hashes"] if h["type_name"] == f"tf2_msgs/msg/{name}")
        assert ours == store.hash_rihs01(f"tf2_msgs/msg/{name}")
    for cname, _, value in store.fielddefs["tf2_msgs/msg/TF2Error"][0]:
        assert getattr(TF2Error, cname) == value


@pytest.fixture(scope="module")
def tree():
    from ehm.description.tree import load_tree

    return load_tree(CONFIG_DIR / "machine" / "wheel_loader_arm.yaml",
                     CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml", CONFIG_DIR / "description" / "visual.yaml")


def test_transforms_fill_a_tfmessage_that_rosbags_reads(tree):
    """FrameTransform → geometry_msgs/TransformStamped in a tf2_msgs/TFMessage: serialised by rclpy,
    deserialised by rosbags (Jazzy store) to the same numbers — what the /tf publisher and the recorder do."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    x = 0.5 * tree.kinematics.stroke
    tfs = tree.transforms(x) + tree.static_transforms()
    msg = TFMessage()
    for t in tfs:
        m = TransformStamped()
        m.header.frame_id, m.child_frame_id = t.parent, t.child
        m.transform.translation.x, m.transform.translation.y, m.transform.translation.z = t.translation
        r = m.transform.rotation
        r.x, r.y, r.z, r.w = t.rotation
        msg.transforms.append(m)
    data = serialize_message(msg)
    assert deserialize_message(data, TFMessage) == msg
    back = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
    for t, m in zip(tfs, back.transforms):
        assert (m.header.frame_id, m.child_frame_id) == (t.parent, t.child)
        assert (m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z,
                m.transform.rotation.w) == t.rotation


def test_markers_fill_visualization_msgs(tree):
    """Every MarkerSpec converts field by field into visualization_msgs/Marker (the node side's job)."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    from ehm.description.markers import MachineMarkers, MarkerParams

    mm = MachineMarkers(tree, load(MarkerParams, CONFIG_DIR / "description" / "visual.yaml", "markers"))
    x = 0.5 * tree.kinematics.stroke
    pose = tree.kinematics.forward(x)
    mm.update_paths(pose, pose)
    arr = MarkerArray()
    for s in mm.markers(x):
        m = Marker()
        m.header.frame_id, m.ns, m.id = s.frame_id, s.ns, s.id
        m.type = getattr(Marker, s.type.upper())
        m.action = Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = s.position
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = s.orientation
        m.scale.x, m.scale.y, m.scale.z = s.scale
        m.color.r, m.color.g, m.color.b, m.color.a = s.color
        m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in s.points]
        m.text = s.text
        arr.markers.append(m)
    assert len({(m.ns, m.id) for m in arr.markers}) == len(arr.markers)
    data = serialize_message(arr)
    back = deserialize_message(data, MarkerArray)          # colours are float32 on the wire
    assert len(back.markers) == len(arr.markers)
    for a, b in zip(arr.markers, back.markers):
        assert (b.ns, b.id, b.type, b.text, b.points) == (a.ns, a.id, a.type, a.text, a.points)
        assert (b.pose, b.scale) == (a.pose, a.scale)
        assert (b.color.r, b.color.g, b.color.b, b.color.a) == pytest.approx((a.color.r, a.color.g, a.color.b,
                                                                              a.color.a), abs=1e-7)
    types = {m.ns: m.type for m in arr.markers}
    assert types["cylinders"] == Marker.CYLINDER and types["payload"] == Marker.SPHERE
    assert np.isfinite([m.pose.position.x for m in arr.markers]).all()
