"""Command line of the live view (``scripts/live.py``, ``python -m ehm.live``, ``scripts/run.py --live``)."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace

USAGE = """Serve a running ehm graph over the Foxglove WebSocket protocol (foxglove-sdk): every ehm topic (cdr,
ros2msg schemas), /ehm/live/tracking (JSON: x - x_p [mm], valve commands, saturation, head/rod pressures,
pump flow, LS pressure, tipping state), and for the arm /ehm/live/scene (foxglove.SceneUpdate: links,
cylinders, payload, tool paths, tipping state) with /ehm/live/tf (foxglove.FrameTransforms).

In Foxglove: Open connection -> Foxglove WebSocket -> ws://localhost:PORT; Layouts -> Import from file ->
config/foxglove/ehm_live_layout.json. The server binds to 127.0.0.1 unless --host says otherwise. Runs until
Ctrl-C (exit code 0); 2 for a bad configuration.
"""


def parse_args(argv=None):
    from ehm.config import CONFIG_DIR

    ap = argparse.ArgumentParser(prog="scripts/live.py", description=USAGE,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--port", type=int, help="TCP port of the WebSocket server (default from the config: 8765; "
                                             "0 = any free port, printed at start)")
    ap.add_argument("--host", help="address to bind (default from the config: 127.0.0.1, loopback only)")
    ap.add_argument("--config", default=str(CONFIG_DIR / "foxglove" / "live.yaml"),
                    help="YAML with section 'live' (ehm.live.bridge.LiveParams)")
    ap.add_argument("--scenario", help="scenario YAML the graph runs (its machine files draw the 3D scene); "
                                       "default: the shipped arm when the graph publishes boom/arm/tilt")
    ap.add_argument("--variant", help="variant of --scenario (default: its first)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID or 42)")
    ap.add_argument("--namespace", default="/ehm",
                    help="namespace of the graph (scripts/run.py --namespace; default %(default)s)")
    ap.add_argument("--write-layout", metavar="PATH",
                    help="write the Foxglove layout JSON to PATH ('-' = stdout) and exit (no ROS)")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    if a.write_layout:
        from ehm.live.layout import layout_json

        text = layout_json()
        if a.write_layout == "-":
            sys.stdout.write(text)
        else:
            with open(a.write_layout, "w", encoding="utf-8") as fh:
                fh.write(text)
        return 0
    from ehm.config import ConfigError, load

    try:
        from ehm.live.bridge import LiveParams

        params = load(LiveParams, a.config, "live")
        params = replace(params, **{k: v for k, v in (("port", a.port), ("host", a.host)) if v is not None})
        scene_for = _scene_source(a.scenario, a.variant)
        from ehm.nodes.topics import check_namespace

        namespace = check_namespace(a.namespace)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"[live] error: {exc}", file=sys.stderr)
        return 2
    if a.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(a.domain_id)
    from ehm.live.bridge import LiveBridge
    from ehm.nodes.process import run_node

    def factory():
        try:
            return LiveBridge(params, scene_for, graph_namespace=namespace)
        except RuntimeError as exc:   # the server could not bind (port in use, ...)
            raise ValueError(f"cannot start the WebSocket server on {params.host}:{params.port}: {exc}") from None

    return run_node(factory, argv=[sys.argv[0]])


def _scene_source(scenario, variant):
    from ehm.live.bridge import default_scene, scene_from_scenario

    if scenario is None:
        return default_scene
    from ehm.sim.scenario import expand_variants, load_scenario_mapping

    runs = expand_variants(load_scenario_mapping(scenario))
    if variant is not None and variant not in runs:
        raise ValueError(f"unknown variant {variant!r}; the scenario has {list(runs)}")
    return scene_from_scenario(runs[variant or next(iter(runs))])
