#!/usr/bin/env python3
"""Keyboard teleop of the working arm's tool: publishes geometry_msgs/TwistStamped on /ehm/cmd_vel.

Like ``teleop_twist_keyboard``: reads single keys from the terminal (raw mode, restored on exit) and
publishes linear.x / linear.z [m/s] and angular.y [rad/s] (tool pitch) in frame ``base_link``, on every
key press and repeated at ``repeat_rate`` Hz in between (so the command node's teleop timeout only
stops the arm when this script stops). With every twist it sends the operator heartbeat
(``std_msgs/Header`` on /ehm/heartbeat, ``frame_id`` = this node's name): a scenario with
``operator.heartbeat_timeout`` stops the machine when this script stops or hangs. Keys: see
``ehm.command.keyboard`` (w/s ±x, r/f ±z, a/d ±pitch, t/+ and g/- speed, space/k stop, Ctrl-C quit).

Usage::

    scripts/teleop_keyboard.py [--config config/teleop_keyboard.yaml] [--repeat-rate HZ]
                               [--topic /ehm/cmd_vel] [--frame-id base_link] [--namespace /ehm]
                               [--ros-args ...]

Speeds and defaults come from the YAML (sections ``keyboard`` and ``publisher``); the flags override
the publisher values. Exit code 0 on Ctrl-C or end of input, 2 if stdin is not a terminal or the
config is invalid.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import os
import select
import signal
import sys
import termios
import time
import tty
from dataclasses import replace

from ehm.command.keyboard import HELP, KeyboardParams, KeyboardPublisherParams, KeyboardTeleop
from ehm.config import CONFIG_DIR, ConfigError, load

DEFAULT_CONFIG = CONFIG_DIR / "teleop_keyboard.yaml"
#: Longest wait [s] for the subscribers to acknowledge the final zero twist on exit.
STOP_ACK_TIMEOUT = 1.0
#: Longest wait for a key when repeating is off [s] (keeps Ctrl-C/rclpy shutdown responsive).
IDLE_POLL = 0.1


def _out(text: str) -> None:
    """Write to the raw terminal (which needs explicit carriage returns)."""
    sys.stdout.write(text.replace("\n", "\r\n"))
    sys.stdout.flush()


def _exit_on_signal(signum, frame):
    raise SystemExit(0)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML with sections keyboard and publisher")
    p.add_argument("--repeat-rate", type=float, default=None, help="re-publish rate [Hz] (0: on key press only)")
    p.add_argument("--topic", default=None, help="TwistStamped topic (default from the config: /ehm/cmd_vel)")
    p.add_argument("--frame-id", default=None, help="header.frame_id (default from the config: base_link)")
    p.add_argument("--namespace", default="/ehm",
                   help="namespace of the graph to reach (scripts/run.py --namespace; default %(default)s)")
    return p.parse_known_args(argv)


def main(argv=None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        kb_params = load(KeyboardParams, args.config, "keyboard")
        pub_params = load(KeyboardPublisherParams, args.config, "publisher")
        overrides = {k: v for k, v in (("repeat_rate", args.repeat_rate), ("topic", args.topic),
                                       ("frame_id", args.frame_id)) if v is not None}
        pub_params = replace(pub_params, **overrides)
        from ehm.nodes.topics import check_namespace, in_namespace

        namespace = check_namespace(args.namespace)
        pub_params = replace(pub_params, topic=in_namespace(pub_params.topic, namespace))
    except (ConfigError, ValueError) as exc:
        print(f"teleop_keyboard: {exc}", file=sys.stderr)
        return 2
    if not sys.stdin.isatty():
        print("teleop_keyboard: stdin is not a terminal (run it in a terminal)", file=sys.stderr)
        return 2

    import rclpy
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import Header

    from ehm.nodes.topics import TOPICS

    rclpy.init(args=["teleop_keyboard", *ros_args])
    node = rclpy.create_node("teleop_keyboard")
    pub = node.create_publisher(TwistStamped, pub_params.topic, 10)
    heartbeat = node.create_publisher(Header, in_namespace(TOPICS["heartbeat"], namespace), 10)
    keys = KeyboardTeleop(kb_params)

    def publish() -> None:
        msg = TwistStamped()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.header.frame_id = pub_params.frame_id
        msg.twist.linear.x, msg.twist.linear.z, msg.twist.angular.y = keys.twist
        pub.publish(msg)
        heartbeat.publish(Header(stamp=msg.header.stamp, frame_id=node.get_name()))

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    period = 1.0 / pub_params.repeat_rate if pub_params.repeat_rate > 0 else None
    # SIGTERM/SIGHUP: leave through the finally block so the terminal is restored
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _exit_on_signal)
    try:
        tty.setraw(fd)
        _out(HELP + f"publishing on {pub_params.topic} (frame {pub_params.frame_id}), "
             f"repeat {pub_params.repeat_rate:g} Hz\n" + keys.status() + "\n")
        next_repeat = time.monotonic() + (period or 0.0)
        while rclpy.ok() and not keys.quit_requested:
            wait = IDLE_POLL if period is None else max(0.0, next_repeat - time.monotonic())
            ready, _, _ = select.select([fd], [], [], wait)
            if ready:
                data = os.read(fd, 1)
                if not data:  # end of input
                    keys.press("\x03")
                else:
                    keys.press(data.decode("latin-1"))
                publish()
                _out("\r\x1b[K" + keys.status())
            elif period is not None:
                publish()
            if period is not None and time.monotonic() >= next_repeat:
                next_repeat = time.monotonic() + period
    except KeyboardInterrupt:  # SIGINT from outside the terminal
        keys.press("\x03")
    finally:
        if rclpy.ok():
            publish()  # zero twist on exit, and make sure it leaves before the node goes away
            from rclpy.duration import Duration

            pub.wait_for_all_acked(Duration(seconds=STOP_ACK_TIMEOUT))
        _out("\nteleop_keyboard: quit\n")
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
