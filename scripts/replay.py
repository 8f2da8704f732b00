#!/usr/bin/env python3
"""Replay a recorded bag onto the ROS graph at its recorded timing:
scripts/replay.py <bag> [--rate 2.0] [--topics /ehm/setpoints /ehm/cmd_vel] [--clock] [--loop]

<bag> is a rosbag2 directory or a run directory holding bag/. Messages are republished as the recorded
CDR bytes (no re-serialisation). Each topic is offered with the reliability and durability its original
publishers offered (the bag's offered_qos_profiles; reliable if they differ or none were recorded) and
a keep-last history of the graph's depth (history and depth are not discoverable, so not recorded), as
`ros2 bag play` does. /clock is only republished with --clock (so nodes with use_sim_time can be driven
from a bag). Topics are named as in the default namespace (``--topics /ehm/setpoints``) and published under
``--namespace`` (default /ehm), whatever namespace the bag was recorded in (``ehm.bag.bag_namespace``): a bag
of ``scripts/run.py --namespace m1`` replays onto /ehm/... unless ``--namespace m1`` is given. Ctrl-C stops.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def replay_qos(connection):
    """The QoS to offer a recorded topic with: the original publishers' reliability and durability if
    they all agree (rosbag2's adapt_offer_to_recorded_offers), else reliable volatile; the graph's
    keep-last depth."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from ehm.nodes.common import qos

    offers = list(getattr(connection.ext, "offered_qos_profiles", []) or [])
    profile = qos()
    rel = {o.reliability.name for o in offers}
    dur = {o.durability.name for o in offers}
    if len(rel) == 1 and rel <= {"RELIABLE", "BEST_EFFORT"}:
        profile.reliability = ReliabilityPolicy[rel.pop()]
    if len(dur) == 1 and dur <= {"VOLATILE", "TRANSIENT_LOCAL"}:
        profile.durability = DurabilityPolicy[dur.pop()]
    return profile


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag")
    ap.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    ap.add_argument("--topics", nargs="+", help="only these topics")
    ap.add_argument("--clock", action="store_true", help="also publish the recorded /clock")
    ap.add_argument("--loop", action="store_true", help="repeat until Ctrl-C")
    ap.add_argument("--start-delay", type=float, default=0.5, help="wait for subscribers to match [s]")
    ap.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                    help="before the first message, wait until every replayed topic has N subscribers "
                         "(at most --wait-timeout; then exit code 3)")
    ap.add_argument("--wait-timeout", type=float, default=60.0, help="longest wait for the subscribers [s]")
    ap.add_argument("--namespace", default="/ehm",
                    help="namespace of the graph to replay onto (scripts/run.py --namespace; default %(default)s)")
    a = ap.parse_args(argv)
    from ehm.nodes.topics import check_namespace, in_namespace, to_default_namespace

    try:
        a.namespace = check_namespace(a.namespace)
    except ValueError as exc:
        print(f"[replay] error: {exc}", file=sys.stderr)
        return 2
    if not a.rate > 0:
        print("[replay] error: --rate must be > 0", file=sys.stderr)
        return 2
    from rosbags.highlevel import AnyReader

    from ehm.analysis.bagdata import find_bag
    from ehm.bag import bag_namespace, typestore

    try:
        bag = find_bag(a.bag)
    except FileNotFoundError as exc:
        print(f"[replay] error: {exc}", file=sys.stderr)
        return 2
    import rclpy

    from ehm.nodes.common import message_class

    rclpy.init()
    node = rclpy.create_node("replay")
    count = 0
    recorded_ns = bag_namespace(bag)
    default = {}   # recorded topic -> its name in the default namespace
    try:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            default = {c.topic: to_default_namespace(c.topic, recorded_ns) for c in reader.connections}
            conns = [c for c in reader.connections if (a.topics is None or default[c.topic] in a.topics)
                     and (a.clock or default[c.topic] != "/clock")]
            if not conns:
                print("[replay] nothing to replay (topic filter?)", file=sys.stderr)
                return 2
            pubs = {c.topic: node.create_publisher(message_class(c.msgtype), in_namespace(default[c.topic], a.namespace),
                                                   replay_qos(c))
                    for c in conns}
            end = time.monotonic() + a.start_delay
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            end = time.monotonic() + a.wait_timeout
            while any(p.get_subscription_count() < a.wait_for_subscribers for p in pubs.values()):
                if time.monotonic() > end:
                    missing = [t for t, p in pubs.items() if p.get_subscription_count() < a.wait_for_subscribers]
                    print(f"[replay] error: fewer than {a.wait_for_subscribers} subscribers on {missing} "
                          f"after {a.wait_timeout:g} s", file=sys.stderr)
                    return 3
                rclpy.spin_once(node, timeout_sec=0.05)
            while True:
                t_bag0, t_wall0 = None, time.monotonic()
                for conn, t, raw in reader.messages(connections=conns):
                    if t_bag0 is None:
                        t_bag0 = t
                    due = t_wall0 + (t - t_bag0) / 1e9 / a.rate
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    pubs[conn.topic].publish(bytes(raw))
                    count += 1
                if not a.loop:
                    break
    except KeyboardInterrupt:
        pass
    finally:
        from rclpy.duration import Duration

        for pub in locals().get("pubs", {}).values():   # let the last messages leave before the node goes
            pub.wait_for_all_acked(Duration(seconds=1.0))
        node.destroy_node()
        rclpy.shutdown()
    print(f"[replay] published {count} messages from {bag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
