"""The live view on running graphs (issue 19, item 1): a WebSocket client speaking the Foxglove protocol
connects to ``scripts/run.py … --live 0`` (lockstep graph) and to ``scripts/live.py`` started beside a
graph already running in real-time mode, subscribes, and decodes what arrives with the schemas the
server advertised (cdr/ros2msg, protobuf, JSON)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from ehm.config import REPO_ROOT
from ehm.kinematics import ARM_CYLINDER_NAMES
from ehm.live.layout import LAYOUT_FILE, referenced_topics
from ehm.live.model import SCENE_TOPIC, TF_TOPIC, TRACKING_TOPIC
from ehm.live.scene import DEFAULT_ARM, ENTITY_IDS, load_scene
from ehm.runner import node_env, python_executable
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from live_client import FoxgloveClient  # noqa: E402

PY = python_executable()
ARM = REPO_ROOT / "config" / "scenarios" / "arm_square.yaml"
SUBSCRIBED = ["/ehm/cylinder_states", "/ehm/planned", "/ehm/hydraulics", "/ehm/controller_state",
              TRACKING_TOPIC, SCENE_TOPIC, TF_TOPIC]
#: Largest |x − x_p| accepted on the tracking channel [mm]. The arm's C1 run tracks within 1 mm offline
#: (README); 5 mm would be the planned position 40 ms out of step at the fastest planned speed 0.12 m/s,
#: i.e. a wrong pairing of state and planner sample, which is what this bound catches.
ERROR_BOUND_MM = 5.0


def _live_topics():
    from ehm.live.bridge import LIVE_TOPIC_TYPES

    return LIVE_TOPIC_TYPES


def _kill(p):
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGINT)
            p.wait(20)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _collect(url: str, until_done, timeout: float = 150.0, client_box=None) -> FoxgloveClient:
    """Connect, subscribe to SUBSCRIBED and read until ``until_done()`` or the timeout (``client_box[0]``
    is set to the client for ``until_done`` to look at)."""
    c = FoxgloveClient(url)
    if client_box is not None:
        client_box[0] = c
    missing = c.wait_for_topics([t for t in SUBSCRIBED if t not in (SCENE_TOPIC, TF_TOPIC)], 60)
    assert not missing, f"not advertised: {missing}"
    # the scene channels appear with the first state of the arm
    assert not c.wait_for_topics([SCENE_TOPIC, TF_TOPIC], 90), "no 3D scene advertised"
    c.subscribe(SUBSCRIBED)
    end = time.monotonic() + timeout
    while time.monotonic() < end and not until_done() and not c.closed:
        c.pump(0.5)
    return c


def _check_messages(c: FoxgloveClient, error_bound_mm=None) -> None:
    """What every live view must serve, decoded with the advertised schemas (``error_bound_mm``: the
    largest |x − x_p| the graph may show)."""
    # channels: every ehm topic as cdr with its ros2msg schema
    for topic, msgtype in _live_topics().items():
        ch = c.by_topic[topic]
        assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == ("cdr", msgtype, "ros2msg"), ch
    assert c.by_topic[SCENE_TOPIC]["schemaName"] == "foxglove.SceneUpdate"
    assert c.by_topic[TRACKING_TOPIC]["encoding"] == "json"
    # the shipped layout reads only what the server offers
    import json

    assert referenced_topics(json.loads((REPO_ROOT / LAYOUT_FILE).read_text())) <= set(c.by_topic)
    for t in SUBSCRIBED:
        assert len(c.messages.get(t, [])) >= 3, f"{t}: {len(c.messages.get(t, []))} messages"
    stroke = [cyl.stroke for cyl in load_scene(*DEFAULT_ARM).tree.description.geometry.cylinders]
    for log_time, m in c.messages["/ehm/cylinder_states"]:
        assert tuple(m.name) == ARM_CYLINDER_NAMES
        assert all(-1e-6 <= x <= s + 1e-6 for x, s in zip(m.position, stroke))
        assert log_time == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec   # the graph's time
    stamps = [t for t, _ in c.messages["/ehm/cylinder_states"]]
    assert stamps == sorted(stamps)
    errs = [e for _, m in c.messages[TRACKING_TOPIC] for e in m.get("error_mm", [])]
    assert errs and all(e is not None and math.isfinite(e) for e in errs)
    for _, m in c.messages[TRACKING_TOPIC]:
        if "error_mm" in m:   # paired with a planner sample not newer than the state
            assert m["planned_age_ms"] >= 0.0
            assert m["error_mm"] == pytest.approx(np.subtract(m["position_mm"], m["planned_mm"]), abs=1e-9)
    if error_bound_mm is not None:
        assert max(abs(e) for e in errs) < error_bound_mm
    assert {m["tipping_state"] for _, m in c.messages[TRACKING_TOPIC] if "tipping_state" in m} <= \
        {"stable", "warning", "tipping"}
    # the scene at a state the tracking channel also carries: its cylinders where the description puts them
    tracking = {t: m for t, m in c.messages[TRACKING_TOPIC]}
    ref = load_scene(*DEFAULT_ARM)
    matched = 0
    for t, up in c.messages[SCENE_TOPIC]:
        assert sorted(e.id for e in up.entities) == sorted(ENTITY_IDS)
        if t not in tracking:
            continue
        x = np.asarray(tracking[t]["position_mm"]) * 1e-3
        want = [s for s in ref.markers.markers(x) if s.ns == "cylinders"]
        got = next(e for e in up.entities if e.id == "cylinders").cylinders
        for s, g in zip(want, got):
            assert [g.pose.position.x, g.pose.position.y, g.pose.position.z] == pytest.approx(s.position, abs=1e-6)
        matched += 1
    assert matched >= 1, "no scene message shares a state with the tracking channel"
    _, tf = c.messages[TF_TOPIC][-1]
    assert {"boom", "arm", "tool"} <= {t.child_frame_id for t in tf.transforms}


def test_run_live_serves_a_lockstep_graph(tmp_path):
    """scripts/run.py --live 0: the bridge starts before the graph, serves it while it runs (lockstep,
    sim time) and stops with the run."""
    p = subprocess.Popen([PY, str(REPO_ROOT / "scripts" / "run.py"), str(ARM), "--variant", "C1", "--duration", "4",
                          "--no-record", "--no-pin", "--quiet", "--live", "0", "--out", str(tmp_path / "run")],
                         env=node_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    lines = []
    try:
        url = None
        for line in p.stdout:
            lines.append(line)
            if "live view: open" in line:
                url = line.split("open ", 1)[1].split()[0]
                break
        assert url, "".join(lines)
        c = _collect(url, until_done=lambda: p.poll() is not None)
        assert c.subprotocol == "foxglove.sdk.v1"
        lines += p.stdout.readlines()
        assert p.wait(60) == 0, "".join(lines)
        assert c.time_ns is not None and c.time_ns >= 3_000_000_000     # the server's time is the sim time
        _check_messages(c, ERROR_BOUND_MM)
        # the bridge stopped with the run: nothing listens on its port any more
        from websockets.exceptions import WebSocketException

        with pytest.raises((OSError, WebSocketException)):
            FoxgloveClient(url, timeout=3).close()
        c.close()
    finally:
        _kill(p)


def test_a_client_offering_only_the_old_subprotocol_name_is_refused(tmp_path):
    """foxglove-sdk's server speaks foxglove.sdk.v1 (the foxglove.websocket.v1 messages under a new name);
    a client that offers only the old name gets HTTP 400 (README says which apps connect)."""
    from websockets.exceptions import InvalidStatus

    from ehm.live.process import LiveProcess

    with LiveProcess(0, echo=None) as live:
        with pytest.raises(InvalidStatus, match="400"):
            FoxgloveClient(live.url, subprotocols=["foxglove.websocket.v1"])
        c = FoxgloveClient(live.url)
        c.pump(1.0)
        assert c.subprotocol == "foxglove.sdk.v1" and c.server_info is not None
        assert set(_live_topics()) <= set(c.by_topic)        # advertised before any publisher exists
        c.close()
    assert live.proc.returncode == 0


def test_bad_live_configuration_is_a_clear_error(tmp_path):
    bad = tmp_path / "live.yaml"
    bad.write_text("live: {port: 70000}\n")
    r = subprocess.run([PY, str(REPO_ROOT / "scripts" / "live.py"), "--config", str(bad)], env=node_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "port must be in [0, 65535]" in r.stderr


@pytest.mark.timing
def test_live_script_serves_a_realtime_graph_already_running(tmp_path):
    """scripts/live.py beside a graph in real-time mode (wall-clock stamps): the same channels and
    values; the stamps advance with the wall clock (ratio within [0.5, 1.5]: the bridge forwards as the
    graph publishes, nothing queues behind the client). No bound on the tracking error: a real-time
    graph on a loaded shared machine skips ticks and tracks far worse than in lockstep (issue 14); the
    view must show what the graph does."""
    from ehm.live.process import LiveProcess

    run = next(iter(expand_variants(load_scenario_mapping(ARM)).values()))
    scen = tmp_path / "arm_realtime.yaml"
    # long enough to be running during the whole check (stopped once the client has what it needs)
    scen.write_text(yaml.safe_dump(deep_merge(run, {"mode": "realtime", "duration": 120.0, "name": "arm_rt"})))
    p = subprocess.Popen([PY, str(REPO_ROOT / "scripts" / "run.py"), str(scen), "--no-record", "--quiet",
                          "--out", str(tmp_path / "run")], env=node_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        log = tmp_path / "run" / "logs" / "actuation.log"
        # The bridge forwards at most topic_rate (50 Hz) per topic; under the real-time profile it is a
        # plain-priority process beside SCHED_FIFO chain processes, so on a loaded 2-core machine it may
        # be served in bursts (a fresh-clone CI run saw 7 states over its first 2 s). The check is that
        # the view follows the graph, not its update rate: it reads until it has MIN_STATES states.
        MIN_STATES = 10
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not (log.exists() and b"EHM_PROGRESS" in log.read_bytes()):
            time.sleep(0.1)
        assert log.exists() and b"EHM_PROGRESS" in log.read_bytes(), "the real-time graph did not start"
        def enough():   # 2 s of graph time, MIN_STATES states and a few messages of every channel
            got = c_box[0].messages
            st = got.get("/ehm/cylinder_states", [])
            return p.poll() is not None or (len(st) >= MIN_STATES and st[-1][0] - st[0][0] >= 2_000_000_000
                                            and all(len(got.get(t, [])) >= 5 for t in SUBSCRIBED))

        with LiveProcess(0, scenario=str(scen), echo=None) as live:
            c_box = [None]
            c = _collect(live.url, until_done=lambda: c_box[0] is not None and enough(), timeout=120,
                         client_box=c_box)
            c.close()
        assert p.poll() is None, "the graph ended before the client had its messages"
        _check_messages(c)
        msgs = c.messages["/ehm/cylinder_states"]
        assert len(msgs) >= MIN_STATES
        t_graph = (msgs[-1][0] - msgs[0][0]) * 1e-9
        assert t_graph >= 2.0
        assert 0.5 <= t_graph / c.wall_span("/ehm/cylinder_states") <= 1.5
    finally:
        _kill(p)
