#!/usr/bin/env python3
"""The operator's e-stop station: engages or releases the latched e-stop of a running graph and, with
``--heartbeat``, sends the operator heartbeat a scenario may require (``operator.heartbeat_timeout``).

The e-stop is ``std_msgs/Bool`` on /ehm/estop with transient-local durability (depth 1): every node that
starts or restarts while this station holds it engaged comes up stopped. The state is re-published every
``--period`` s while the station runs; the latched value lives as long as its publisher, so keep the
station running for as long as the state must hold (Ctrl-C ends it; the nodes keep the last state they
received).

Usage::

    scripts/estop.py engage            # stop the machine, hold it stopped until Ctrl-C
    scripts/estop.py release --heartbeat [--source estop] [--rate 20]
                                       # released, and the operator heartbeat at 20 Hz
    scripts/estop.py engage --once     # publish, wait until the subscribers have it, exit

Exit code 0 on Ctrl-C or after ``--once``; 2 on bad arguments.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import signal
import sys

#: Longest wait [s] for the subscribers to acknowledge the state with --once.
ACK_TIMEOUT = 2.0


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("state", choices=("engage", "release"))
    p.add_argument("--period", type=float, default=1.0, help="re-publish period of the e-stop state [s]")
    p.add_argument("--heartbeat", action="store_true", help="also send the operator heartbeat")
    p.add_argument("--source", default="estop",
                   help="heartbeat source name (the scenario's operator.heartbeat_source); also the node name")
    p.add_argument("--rate", type=float, default=20.0, help="heartbeat rate [Hz]")
    p.add_argument("--once", action="store_true", help="publish once, wait for the acknowledgements, exit")
    p.add_argument("--namespace", default="/ehm",
                   help="namespace of the graph to reach (scripts/run.py --namespace; default %(default)s)")
    args, ros_args = p.parse_known_args(argv)
    if not args.period > 0 or not args.rate > 0:
        p.error("--period and --rate must be > 0")
    from ehm.nodes.topics import check_namespace

    try:
        args.namespace = check_namespace(args.namespace)
    except ValueError as exc:
        p.error(str(exc))
    return args, ros_args


def main(argv=None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    import rclpy
    from rclpy.duration import Duration
    from std_msgs.msg import Bool, Header

    from ehm.nodes.qos import latched_qos, qos
    from ehm.nodes.topics import TOPICS, in_namespace

    estop_topic, heartbeat_topic = (in_namespace(TOPICS[k], args.namespace) for k in ("estop", "heartbeat"))
    rclpy.init(args=["estop", *ros_args])
    node = rclpy.create_node(args.source)
    engaged = args.state == "engage"
    pub = node.create_publisher(Bool, estop_topic, latched_qos())
    hb = node.create_publisher(Header, heartbeat_topic, qos(10)) if args.heartbeat else None
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        pub.publish(Bool(data=engaged))
        print(f"estop: {'engaged' if engaged else 'released'} on {estop_topic}"
              + (f", heartbeat '{args.source}' at {args.rate:g} Hz" if hb else ""), flush=True)
        if args.once:
            pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
            return 0
        node.create_timer(args.period, lambda: pub.publish(Bool(data=engaged)))
        if hb is not None:
            node.create_timer(1.0 / args.rate, lambda: hb.publish(
                Header(stamp=node.get_clock().now().to_msg(), frame_id=args.source)))
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
