"""ehm_msgs: every custom message round-trips between two real rclpy nodes, and through an MCAP bag
(rosbags AnyReader with the Jazzy typestore + registered types, and the plain mcap reader)."""

from __future__ import annotations

import math

import pytest

from ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros


def _samples():
    from builtin_interfaces.msg import Time
    from ehm_msgs.msg import ControllerState, CylinderStateBatch, CylinderTrajectory, HydraulicState, ValveCommand
    from std_msgs.msg import Header

    h = Header(stamp=Time(sec=3, nanosec=250_000_000), frame_id="base_link")
    names = ["boom", "arm", "tilt"]
    return {
        "CylinderTrajectory": CylinderTrajectory(
            header=h, name=names, position=[0.1, 0.2, 0.3], velocity=[0.01, -0.02, 0.0],
            acceleration=[0.5, -0.5, 0.0], velocity_min=[-0.2] * 3, velocity_max=[0.25] * 3,
            acceleration_min=[-1.0] * 3, acceleration_max=[1.5] * 3),
        "ValveCommand": ValveCommand(header=h, name=names, command=[1e-4, -2e-4, 0.0],
                                     mode=ValveCommand.MODE_FLOW),
        "HydraulicState": HydraulicState(
            header=h, name=names, head_pressure=[5e6, 6e6, 7e6], rod_pressure=[1e6, 2e6, 3e6],
            head_flow=[1e-4, 0.0, -1e-4], rod_flow=[5e-5, 0.0, -5e-5], supply_pressure=1.8e7,
            pump_flow=2e-4, load_sensing_pressure=1.6e7, tipping_moment=-1234.5, tank_pressure=3e5),
        "ControllerState": ControllerState(
            header=h, controller="arc", name=["cylinder"], reference_position=[0.25],
            reference_velocity=[0.2], position_error=[1e-5], velocity_error=[-1e-4], command=[0.3],
            saturated=[False], parameter_names=["theta1", "theta2"], parameter_estimates=[0.01, 2.0],
            load_force_estimate=[-1000.0]),
        "CylinderStateBatch": CylinderStateBatch(
            header=h, name=names, stamp=[Time(sec=3, nanosec=249_000_000), h.stamp],
            position=[0.1, 0.2, 0.3, 0.11, 0.21, 0.31], velocity=[0.01, 0.0, -0.01] * 2,
            effort=[1e4, -2e4, 3e4] * 2),
    }


def _fields_equal(a, b) -> bool:
    """Compare two messages field by field (works across rclpy and rosbags/mcap message classes)."""
    for name in a.get_fields_and_field_types():
        va, vb = getattr(a, name), getattr(b, name, None)
        if hasattr(va, "get_fields_and_field_types"):
            if not _fields_equal(va, vb):
                return False
        elif isinstance(va, (list, tuple)) and va and hasattr(va[0], "get_fields_and_field_types"):
            if len(va) != len(vb) or not all(_fields_equal(x, y) for x, y in zip(va, vb)):
                return False
        elif isinstance(va, (list, tuple)) or hasattr(va, "tolist"):
            la = list(va.tolist() if hasattr(va, "tolist") else va)
            lb = list(vb.tolist() if hasattr(vb, "tolist") else vb)
            if la != lb:
                return False
        elif isinstance(va, float):
            if not math.isclose(va, float(vb), rel_tol=0, abs_tol=0):
                return False
        elif va != vb:
            return False
    return True


@pytest.mark.parametrize("msg_name", ["CylinderTrajectory", "ValveCommand", "HydraulicState", "ControllerState",
                                      "CylinderStateBatch"])
def test_round_trip_between_two_nodes(msg_name):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    sample = _samples()[msg_name]
    with ros_context() as ctx:
        pub_node = rclpy.create_node("ehm_test_pub", context=ctx)
        sub_node = rclpy.create_node("ehm_test_sub", context=ctx)
        got = []
        pub = pub_node.create_publisher(type(sample), "/ehm/test_" + msg_name.lower(), 10)
        sub_node.create_subscription(type(sample), "/ehm/test_" + msg_name.lower(), got.append, 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(pub_node)
        ex.add_node(sub_node)

        def published_and_received():
            if not got:
                pub.publish(sample)
            return bool(got)

        assert spin_until(ex, published_and_received, timeout=15.0), "no message received"
        assert _fields_equal(sample, got[0])
        ex.shutdown()
        pub_node.destroy_node()
        sub_node.destroy_node()


def test_every_message_through_an_mcap_bag(tmp_path):
    """Raw CDR bytes from a real subscription -> BagWriter -> AnyReader and mcap reader, field-equal."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from ehm.bag import BagWriter, read_messages

    samples = _samples()
    raw: dict[str, list[bytes]] = {k: [] for k in samples}
    with ros_context() as ctx:
        node = rclpy.create_node("ehm_test_bag", context=ctx)
        pubs = {}
        for name, msg in samples.items():
            topic = f"/ehm/bagtest/{name}"
            pubs[name] = node.create_publisher(type(msg), topic, 10)
            node.create_subscription(type(msg), topic, raw[name].append, 10, raw=True)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)

        def all_received():
            for name, msg in samples.items():
                if not raw[name]:
                    pubs[name].publish(msg)
            return all(raw.values())

        assert spin_until(ex, all_received, timeout=15.0)
        ex.shutdown()
        node.destroy_node()

    bag = tmp_path / "msgs_bag"
    with BagWriter(bag) as w:
        for i, (name, chunks) in enumerate(raw.items()):
            w.add_topic(f"/ehm/bagtest/{name}", f"ehm_msgs/msg/{name}")
            w.write(f"/ehm/bagtest/{name}", 1_000_000_000 + i, chunks[0])
    assert (bag / "metadata.yaml").is_file()

    # rosbags AnyReader (Jazzy typestore + ehm_msgs registered)
    read = {topic.rsplit("/", 1)[1]: msg for topic, _, _, msg in read_messages(bag)}
    assert set(read) == set(samples)
    for name, msg in samples.items():
        assert _fields_equal(msg, read[name]), name

    # plain mcap reader with the ros2 decoder (schemas from the file itself)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(bag / f"{bag.name}_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        decoded = {ch.topic.rsplit("/", 1)[1]: m for _, ch, _, m in reader.iter_decoded_messages()}
    assert set(decoded) == set(samples)
    assert list(decoded["HydraulicState"].head_pressure) == [5e6, 6e6, 7e6]
    assert decoded["ControllerState"].controller == "arc"
    assert list(decoded["CylinderTrajectory"].velocity_max) == [0.25] * 3


def test_state_batch_gathers_states_and_validates():
    """StateBatch -> CylinderStateBatch -> batch_measurements gives back every state, in the reader's name
    order; malformed batches are ValueErrors naming the problem."""
    import numpy as np
    from ehm_msgs.msg import CylinderStateBatch

    from ehm.nodes.common import StateBatch, batch_measurements, joint_state_msg

    names = ["boom", "arm", "tilt"]
    batch = StateBatch(names)
    with pytest.raises(ValueError, match="empty"):
        batch.message()
    states = [(k * 1_000_000, [0.1 + k, 0.2, 0.3], [0.01 * k, 0.0, -0.01], [1.0, 2.0, 3.0]) for k in range(1, 4)]
    for ns, x, v, f in states:
        batch.add(ns, joint_state_msg(ns, names, x, v, f))
    msg = batch.message()
    assert len(batch) == 3 and msg.header.stamp == msg.stamp[-1]
    got = batch_measurements(["tilt", "boom", "arm"], msg)
    assert [ns for ns, _ in got] == [ns for ns, *_ in states]
    for (ns, x, v, _), (_, m) in zip(states, got):
        assert m.position.tolist() == [x[2], x[0], x[1]] and m.velocity.tolist() == [v[2], v[0], v[1]]
        assert np.all(np.isnan(m.head_pressure))
    batch.clear()
    assert len(batch) == 0

    def bad(**changes):
        m = CylinderStateBatch(
            header=msg.header, name=list(msg.name), stamp=list(msg.stamp), position=list(msg.position),
            velocity=list(msg.velocity), effort=list(msg.effort))
        for k, val in changes.items():
            setattr(m, k, val)
        return m

    with pytest.raises(ValueError, match="no samples"):
        batch_measurements(names, bad(stamp=[], position=[], velocity=[], effort=[]))
    with pytest.raises(ValueError, match="position"):
        batch_measurements(names, bad(position=list(msg.position)[:-1]))
    with pytest.raises(ValueError, match="velocity"):
        batch_measurements(names, bad(velocity=[math.nan] * 9))
    with pytest.raises(ValueError, match="do not match"):
        batch_measurements(names, bad(name=["boom", "arm", "bucket"]))
    with pytest.raises(ValueError, match="increasing"):
        batch_measurements(names, bad(stamp=[msg.stamp[1], msg.stamp[0], msg.stamp[2]]))
