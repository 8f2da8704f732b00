#!/usr/bin/env python3
"""Run a scenario on the ROS 2 node graph (command, planner, controller, actuation, recorder as separate
processes) and record it: scripts/run.py config/scenarios/case1_constrained.yaml [--out bags/NAME].

Bags (rosbag2 directory, MCAP) go to <out>/<variant>/bag (or <out>/bag for a scenario without variants);
node parameters and logs sit next to them. With --live PORT the graph is served live in Foxglove on
ws://127.0.0.1:PORT while it runs (scripts/live.py; layout config/foxglove/ehm_live_layout.json).
The controller and the actuation node are managed (lifecycle) nodes: a lifecycle manager process configures
and activates them before the run starts and deactivates them at its end or on Ctrl-C; a node stuck in or
failing a transition is reported by name and transition and fails the run.
Exit code: 0 if every run completed and no node died.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from ehm.config import ConfigError  # noqa: E402
from ehm.runner import run_scenario_file  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", help="scenario YAML (e.g. config/scenarios/case1_constrained.yaml)")
    ap.add_argument("--out", help="output directory (default bags/<scenario name>)")
    ap.add_argument("--variant", action="append", help="run only this variant (repeatable)")
    ap.add_argument("--duration", type=float, help="override the scenario duration [s]")
    ap.add_argument("--no-record", action="store_true", help="do not start the recorder")
    ap.add_argument("--executor", choices=("single", "events"), default="events",
                    help="rclpy executor of the nodes (default: events)")
    ap.add_argument("--timeout", type=float, help="abort a run after this many wall seconds")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for the nodes (default: $ROS_DOMAIN_ID or 42)")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    ap.add_argument("--best-effort", action="store_true", help="best-effort QoS on the control topics")
    ap.add_argument("--drop", type=float, default=0.0, metavar="FRACTION",
                    help="fault injection: drop this fraction of the control-topic messages (realtime mode)")
    ap.add_argument("--drop-seed", type=int, default=0, help="seed of the message-loss injection")
    ap.add_argument("--no-pin", action="store_true",
                    help="do not pin the actuation and controller nodes to a CPU each (pinned by default)")
    ap.add_argument("--no-rt-profile", action="store_true",
                    help="real-time mode: no real-time profile (config/realtime.yaml: SCHED_FIFO, mlockall, "
                         "gc freeze, pinning) for the nodes of the 1 kHz chain")
    ap.add_argument("--no-description", action="store_true",
                    help="do not start the description node (/joint_states, /tf, /robot_description, markers)")
    ap.add_argument("--single-process", action="store_true",
                    help="run all nodes in this process on one executor (faster; same results)")
    ap.add_argument("--compose", metavar="NODE,NODE", type=lambda v: tuple(n for n in v.split(",") if n),
                    default=(), help="run these nodes in one process on one executor, as a component container "
                                     "(e.g. controller,actuation: no inter-process hop on the 1 kHz chain)")
    ap.add_argument("--live", type=int, metavar="PORT",
                    help="serve the graph live in Foxglove on ws://127.0.0.1:PORT (0: any free port; scripts/live.py)")
    ap.add_argument("--netns", action="append", default=[], metavar="NODE=NAMESPACE",
                    help="run NODE inside this network namespace (repeatable; another host's stand-in: "
                         "the graph then talks UDP on the namespaces' subnet)")
    ap.add_argument("--namespace", metavar="NAME",
                    help="run the whole graph under ROS namespace /NAME (default /ehm): topics /NAME/cylinder_states, "
                         "..., nodes /NAME/controller, ...; graphs in different namespaces share a ROS domain")
    a = ap.parse_args(argv)
    try:
        a.hosts = parse_hosts(a.netns)
    except ValueError as exc:
        ap.error(str(exc))
    live = None
    if a.live is not None:
        from ehm.live.process import LiveProcess

        try:
            live = LiveProcess(a.live, scenario=a.scenario, domain_id=a.domain_id, namespace=a.namespace)
        except RuntimeError as exc:
            print(f"[run] error: {exc}", file=sys.stderr)
            return 2
        print(f"[run] live view: open {live.url} in Foxglove (layout config/foxglove/ehm_live_layout.json)",
              flush=True)
    try:
        return _run(a)
    finally:
        if live is not None:
            live.stop()


def parse_hosts(items) -> dict[str, str]:
    """``["controller=hostA", ...]`` -> {node: network namespace}."""
    hosts = {}
    for item in items:
        node, sep, ns = item.partition("=")
        if not sep or not node or not ns:
            raise ValueError(f"--netns takes NODE=NAMESPACE, got {item!r}")
        hosts[node] = ns
    return hosts


def _run(a) -> int:
    overrides = {"duration": a.duration} if a.duration else None
    try:
        results = run_scenario_file(a.scenario, out=a.out, variants=a.variant, record=not a.no_record,
                                    executor=a.executor, timeout=a.timeout, show_progress=not a.quiet,
                                    overrides=overrides, domain_id=a.domain_id,
                                    single_process=a.single_process, pin=not a.no_pin,
                                    description=not a.no_description, hosts=a.hosts, namespace=a.namespace,
                                    rt_profile=not a.no_rt_profile,
                                    observers=("live_bridge",) if a.live is not None else (),
                                    compose=a.compose,
                                    node_options={"all": {"best_effort": a.best_effort, "drop_fraction": a.drop,
                                                          "drop_seed": a.drop_seed}})
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"[run] error: {exc}", file=sys.stderr)
        return 2
    for r in results:
        status = "ok" if r.ok else "FAILED (" + ", ".join(r.died or ["interrupted"]) + ")"
        print(f"[run] {r.name}: {status}; bag {os.path.relpath(r.bag)}")
    if any(r.interrupted for r in results):
        return 130
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
