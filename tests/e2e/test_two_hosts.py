"""Two hosts (issue 16, item 7): two network namespaces joined by a veth pair stand in for two machines on
one subnet (addresses inside that pair only). Controller + actuation run in one, planner + command +
recorder + description in the other; discovery and every message go over UDP across the pair (no shared
memory, ``ehm.runner.HOSTS_ENV``). The lockstep bag equals the one-host run's, message for message, and the
veth counters show that the traffic crossed it."""

from __future__ import annotations

import os
import subprocess
import uuid
from pathlib import Path

import pytest

from ehm.runner import GraphRun
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

# timing: two whole lockstep runs through the runner (serial phase). It was slow for a while: the runner's
# one-host bag came 20 messages short (all of /ehm/setpoints) in 2 of 4 fresh-clone runs. Cause: the
# description node reads the planner-rate states without being counted in the lockstep's start conditions,
# so the actuation node started while the command node had not matched yet; state 0 was lost for it and the
# chain stalled 2 s (command node presumed dead). Fixed by exact counts (Schedule.wait_for extra_readers)
# and by each node waiting for its own publishers to match before its first output (LayerNode._first_act).
pytestmark = [pytest.mark.ros, pytest.mark.timing]
ROOT = Path(__file__).resolve().parents[2]
#: Nodes of each host.
HOST_A = ("controller", "actuation")
HOST_B = ("planner", "command", "recorder", "description")
#: Bytes that at least must cross the veth pair in 1 s of case 1 (the 1 kHz state and command alone are
#: ≈ 2 × 1000 × 100 B = 200 kB; discovery traffic is far less).
MIN_CROSSING_BYTES = 150_000


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)


@pytest.fixture
def two_hosts():
    """(namespace A, namespace B, veth name in A); removed afterwards."""
    tag = uuid.uuid4().hex[:6]
    a, b, va, vb = f"ehmA{tag}", f"ehmB{tag}", f"va{tag}", f"vb{tag}"
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    made = []
    try:
        for ns in (a, b):
            r = _ip("netns", "add", ns)
            if r.returncode:
                pytest.skip(f"ip netns add failed: {r.stderr.strip()}")
            made.append(ns)
        subnet = 10 + int(tag[:2], 16) % 200     # a /24 of our own inside 10.0.0.0/8, per test run
        steps = [("link", "add", va, "type", "veth", "peer", "name", vb),
                 ("link", "set", va, "netns", a), ("link", "set", vb, "netns", b),
                 ("-n", a, "addr", "add", f"10.{subnet}.7.1/24", "dev", va),
                 ("-n", b, "addr", "add", f"10.{subnet}.7.2/24", "dev", vb),
                 ("-n", a, "link", "set", va, "up"), ("-n", b, "link", "set", vb, "up"),
                 ("-n", a, "link", "set", "lo", "up"), ("-n", b, "link", "set", "lo", "up")]
        for s in steps:
            r = _ip(*s)
            assert r.returncode == 0, f"ip {' '.join(s)}: {r.stderr}"
        yield a, b, va
    finally:
        for ns in made:
            _ip("netns", "del", ns)


def _bytes(ns: str, dev: str) -> int:
    r = subprocess.run(["ip", "netns", "exec", ns, "cat", f"/sys/class/net/{dev}/statistics/tx_bytes",
                        f"/sys/class/net/{dev}/statistics/rx_bytes"], capture_output=True, text=True, timeout=30)
    return sum(int(v) for v in r.stdout.split())


def _payloads(bag: Path):
    from rosbags.highlevel import AnyReader

    from ehm.bag import typestore

    with AnyReader([bag], default_typestore=typestore()) as r:
        return sorted((c.topic, t, bytes(raw)) for c, t, raw in r.messages())


def test_graph_on_two_hosts_gives_the_one_host_bag(two_hosts, tmp_path):
    a, b, va = two_hosts
    mapping = next(iter(expand_variants(load_scenario_mapping(ROOT / "config" / "scenarios" /
                                                              "case1_constrained.yaml")).values()))
    mapping = deep_merge(mapping, {"duration": 1.0})
    one = GraphRun("one_host", mapping, tmp_path / "one").run(timeout=240, show_progress=False)
    assert one.ok, one
    before = _bytes(a, va)
    hosts = {**{n: a for n in HOST_A}, **{n: b for n in HOST_B}}
    two = GraphRun("two_hosts", mapping, tmp_path / "two", hosts=hosts).run(timeout=240, show_progress=False)
    crossed = _bytes(a, va) - before
    assert two.ok, (two, (tmp_path / "two" / "logs" / "actuation.log").read_text()[-3000:])
    assert crossed >= MIN_CROSSING_BYTES, f"only {crossed} B crossed the veth pair: not a two-host run"
    p1, p2 = _payloads(one.bag), _payloads(two.bag)
    assert len(p1) == len(p2) > 1000
    assert p1 == p2, "the two-host bag differs from the one-host bag"


def test_hosts_are_validated():
    mapping = next(iter(expand_variants(load_scenario_mapping(ROOT / "config" / "scenarios" /
                                                              "case1_constrained.yaml")).values()))
    with pytest.raises(ValueError, match="unknown node"):
        GraphRun("x", mapping, Path("/nonexistent"), hosts={"contoller": "a"})
