#!/usr/bin/env python3
"""Send a trajectory goal to the command node's action /ehm/command/follow_joint_trajectory
(ehm_msgs/action/FollowJointTrajectory), print its feedback and result.

The goal comes from a YAML file (the format of a scenario's goal, ehm.command.goal_source):

    joint_names: [boom_joint, arm_joint, tilt_joint]        # or the cylinders: [boom, arm, tilt]
    points:
      - {time_from_start: 2.0, positions: [0.6, -1.8, 0.1], velocities: [0.0, 0.0, 0.0]}
    goal_tolerance: [{name: boom_joint, position: 0.01}]   # optional, as path_tolerance
    goal_time_tolerance: 1.0                                # optional [s]

or from the command line: --names and one --point T P1 P2 ... per point (positions only: linear
interpolation; add --rest to give every point zero velocities, a cubic at rest in each point).

  scripts/send_goal.py goal.yaml
  scripts/send_goal.py --names boom_joint arm_joint tilt_joint --point 3 0.6 -1.8 0.1 --rest
  scripts/send_goal.py goal.yaml --cancel-after 1.5      # cancel it 1.5 s after it was accepted

Needs a running graph in trajectory mode (e.g. scripts/run.py config/scenarios/arm_goal.yaml) on the same
ROS_DOMAIN_ID. Exit code: 0 the goal succeeded; 1 it ended otherwise (aborted, canceled; the result's
error code and message are printed); 2 bad input; 3 no action server or the goal was rejected; 4 no
result within --timeout.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from ehm.config import ConfigError  # noqa: E402

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_NO_SERVER, EXIT_TIMEOUT = 0, 1, 2, 3, 4


def goal_from_args(a):
    """A TrajectoryGoal from the file or the --names/--point options (ConfigError/ValueError if bad)."""
    from ehm.command.goal_source import goal_from_mapping
    from ehm.config import load_yaml

    if a.goal_file:
        if a.names or a.point:
            raise ValueError("give a goal file or --names/--point, not both")
        data = load_yaml(a.goal_file)
        return goal_from_mapping(data, "goal")
    if not a.names or not a.point:
        raise ValueError("give a goal file, or --names and at least one --point")
    points = []
    for k, p in enumerate(a.point):
        if len(p) != len(a.names) + 1:
            raise ValueError(f"--point {k}: expected a time and {len(a.names)} positions, got {len(p)} numbers")
        try:
            vals = [float(v) for v in p]
        except ValueError:
            raise ValueError(f"--point {k}: not numbers: {p}") from None
        pt = {"time_from_start": vals[0], "positions": vals[1:]}
        if a.rest:
            pt["velocities"] = [0.0] * len(a.names)
        points.append(pt)
    data = {"joint_names": list(a.names), "points": points}
    if a.goal_time_tolerance is not None:
        data["goal_time_tolerance"] = a.goal_time_tolerance
    return goal_from_mapping(data, "goal")


def fmt(values) -> str:
    return "[" + ", ".join(f"{v:+.4f}" for v in values) + "]"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("goal_file", nargs="?", help="goal YAML (see above)")
    ap.add_argument("--names", nargs="+", help="joint or cylinder names of the goal")
    ap.add_argument("--point", nargs="+", action="append", metavar="T_OR_P",
                    help="one point: time_from_start [s] then one position per name (repeatable)")
    ap.add_argument("--rest", action="store_true", help="zero velocities in every point (cubic, at rest)")
    ap.add_argument("--goal-time-tolerance", type=float, help="[s] (default: the executor's)")
    ap.add_argument("--action", default="/ehm/command/follow_joint_trajectory", help="action name (default %(default)s)")
    ap.add_argument("--namespace", help="the graph's namespace (scripts/run.py --namespace; default /ehm): the "
                    "action of its command node")
    ap.add_argument("--timeout", type=float, default=120.0,
                    help="give up waiting for the result after this many wall seconds (default %(default)s)")
    ap.add_argument("--server-timeout", type=float, default=10.0,
                    help="wall seconds to wait for the action server (default %(default)s)")
    ap.add_argument("--cancel-after", type=float, metavar="S",
                    help="request a cancel this many wall seconds after the goal was accepted")
    ap.add_argument("--feedback-period", type=float, default=0.5,
                    help="print feedback at most this often [s wall] (default %(default)s; 0: none)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 42)")
    a = ap.parse_args(argv)
    try:
        goal = goal_from_args(a)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"[send_goal] error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    if a.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(a.domain_id)
    os.environ.setdefault("ROS_DOMAIN_ID", "42")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return send(goal, a)


def send(goal, a) -> int:
    import rclpy
    from rclpy.action import ActionClient

    from ehm.nodes import goal_msgs as gm

    rclpy.init()
    node = rclpy.create_node("send_goal")
    try:
        if a.namespace:   # the command node of that graph
            from ehm.nodes.topics import check_namespace

            a.action = check_namespace(a.namespace) + "/command/follow_joint_trajectory"
        client = ActionClient(node, gm.FollowJointTrajectory, a.action)
        if not client.wait_for_server(timeout_sec=a.server_timeout):
            print(f"[send_goal] no action server {a.action} within {a.server_timeout:g} s (is a graph in trajectory "
                  f"mode running on ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}?)", file=sys.stderr)
            return EXIT_NO_SERVER
        last = {"t": -math.inf}

        def on_feedback(msg):
            fb = msg.feedback
            now = time.monotonic()
            if a.feedback_period > 0 and now - last["t"] >= a.feedback_period:
                last["t"] = now
                t = fb.header.stamp.sec + fb.header.stamp.nanosec * 1e-9
                print(f"[feedback] t = {t:8.3f} s  desired {fmt(fb.desired.positions)}  actual "
                      f"{fmt(fb.actual.positions)}  error {fmt(fb.error.positions)}", flush=True)

        print(f"[send_goal] sending {len(goal.points)} point(s) for {list(goal.joint_names)} to {a.action}", flush=True)
        send_future = client.send_goal_async(gm.goal_to_msg(goal), feedback_callback=on_feedback)
        deadline = time.monotonic() + a.timeout
        while not send_future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        if not send_future.done():
            print("[send_goal] no answer to the goal request", file=sys.stderr)
            return EXIT_TIMEOUT
        handle = send_future.result()
        if not handle.accepted:
            print("[send_goal] goal rejected by the action server", file=sys.stderr)
            return EXIT_NO_SERVER
        accepted_at = time.monotonic()
        result_future = handle.get_result_async()
        cancel_sent = False
        try:
            while not result_future.done() and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
                if a.cancel_after is not None and not cancel_sent and time.monotonic() - accepted_at >= a.cancel_after:
                    print("[send_goal] requesting cancel", flush=True)
                    handle.cancel_goal_async()
                    cancel_sent = True
        except KeyboardInterrupt:
            print("[send_goal] interrupted: cancelling the goal", file=sys.stderr)
            fut = handle.cancel_goal_async()
            end = time.monotonic() + 2.0
            while not fut.done() and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            return 130
        if not result_future.done():
            print(f"[send_goal] no result within {a.timeout:g} s", file=sys.stderr)
            return EXIT_TIMEOUT
        res = result_future.result().result
        codes = {v: k for k, v in vars(gm.FollowJointTrajectory.Result).items()
                 if k.isupper() and isinstance(v, int)}
        name = codes.get(res.error_code, str(res.error_code))
        print(f"[result] {name} ({res.error_code})" + (f": {res.error_string}" if res.error_string else ""))
        if res.joint_names:
            print(f"[result] final error {list(res.joint_names)}: position {fmt(res.final_error.positions)}, "
                  f"velocity {fmt(res.final_error.velocities)}")
        return EXIT_OK if res.error_code == gm.FollowJointTrajectory.Result.SUCCESSFUL else EXIT_FAILED
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main())
