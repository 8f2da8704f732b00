"""The real-time profile (ehm.realtime.profile): what it asks the OS for, the not-permitted path (one
warning, plain scheduler), the collector discipline, and its configuration. The OS calls are mocked
where they would change the test process's scheduling; gc is restored after each test."""

from __future__ import annotations

import gc
import os

import pytest

from ehm.config import ConfigError, from_mapping
from ehm.realtime import profile as rp

PROFILE = rp.RealtimeProfile(priority={"control": 80}, lock_memory=True, gc_freeze=True, cpu={"control": -1})


@pytest.fixture(autouse=True)
def _restore_gc():
    was = gc.isenabled()
    yield
    gc.unfreeze()
    if was:
        gc.enable()


@pytest.fixture
def os_calls(monkeypatch):
    """Record the scheduler, affinity and mlockall calls instead of making them."""
    calls = {"fifo": [], "cpu": [], "mlock": 0}
    monkeypatch.setattr(rp, "set_fifo", lambda prio, tids: calls["fifo"].append((prio, list(tids))))
    monkeypatch.setattr(rp, "set_cpu", lambda cpu, tids: calls["cpu"].append((cpu, list(tids))))

    def mlock():
        calls["mlock"] += 1
    monkeypatch.setattr(rp, "lock_memory", mlock)
    return calls


def test_shipped_profile_loads_and_names_the_chain():
    p = rp.load_profile()
    assert p.enabled and p.lock_memory and p.gc_freeze
    # the 1 kHz chain runs above the planner, which runs above the command node
    assert p.priority["controller"] == p.priority["actuation"] > p.priority["planner"] > p.priority["command"] >= 1
    assert set(p.priority) == {"actuation", "controller", "planner", "command"}   # not the recorder


def test_permitted_path_applies_everything_to_every_thread(os_calls):
    warnings = []
    done = rp.apply(PROFILE, "control", warn=warnings.append)
    tids = rp.thread_ids()
    assert os.getpid() in tids
    assert os_calls["fifo"] == [(80, tids)]
    assert os_calls["cpu"] == [(sorted(os.sched_getaffinity(0))[-1], tids)]
    assert os_calls["mlock"] == 1
    assert done.fifo_priority == 80 and done.memory_locked and done.gc_frozen
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    assert warnings == []
    assert "SCHED_FIFO 80" in done.summary()


def test_not_permitted_gives_one_warning_and_the_plain_scheduler(monkeypatch, os_calls):
    def refuse_fifo(prio, tids):
        raise PermissionError(1, "Operation not permitted")

    def refuse_mlock():
        raise OSError(1, "Operation not permitted")
    monkeypatch.setattr(rp, "set_fifo", refuse_fifo)
    monkeypatch.setattr(rp, "lock_memory", refuse_mlock)
    warnings = []
    done = rp.apply(PROFILE, "control", warn=warnings.append)
    assert len(warnings) == 1                       # one warning for everything refused
    assert "not permitted" in warnings[0] and "SCHED_FIFO 80" in warnings[0] and "mlockall" in warnings[0]
    assert "plain scheduler" in warnings[0]
    assert done.fifo_priority == 0 and not done.memory_locked
    assert "SCHED_OTHER" in done.summary()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER     # this process was never switched
    # what needs no privilege still applies
    assert done.gc_frozen and done.cpu is not None and os_calls["cpu"]


def test_real_refusal_without_privilege_is_caught():
    """The real OS call, from a process without the privilege (a child that drops root or has no
    RLIMIT_RTPRIO): the refusal becomes the warning, never an exception."""
    import subprocess
    import sys

    code = (
        "import os, resource, sys\n"
        "from ehm.realtime import profile as rp\n"    # imported before the privileges go
        "if os.geteuid() == 0:\n"
        "    os.setgid(65534); os.setuid(65534)\n"
        "resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))\n"
        "w = []\n"
        "d = rp.apply(rp.RealtimeProfile(priority={'x': 10}, lock_memory=False, gc_freeze=False), 'x', warn=w.append)\n"
        "assert d.fifo_priority == 0 and len(w) == 1 and 'SCHED_FIFO 10' in w[0], (d, w)\n"
        "assert os.sched_getscheduler(0) == os.SCHED_OTHER\n"
        "assert not rp.fifo_permitted()\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_disabled_profile_does_nothing(os_calls):
    done = rp.apply(rp.RealtimeProfile(enabled=False, priority={"control": 80}), "control")
    assert os_calls == {"fifo": [], "cpu": [], "mlock": 0} and gc.isenabled() and not done.gc_frozen


def test_role_without_priority_stays_on_plain_scheduler(os_calls):
    done = rp.apply(PROFILE, "recorder")
    assert os_calls["fifo"] == [] and os_calls["cpu"] == [] and done.fifo_priority == 0


def test_collector_discipline_no_collection_after_freeze(os_calls):
    """After apply, creating cyclic garbage never triggers a collection (gc callbacks see none) until
    collect_young is called, which finds it."""
    rp.apply(PROFILE, "control")
    seen = []
    cb = lambda phase, info: seen.append(phase)  # noqa: E731
    gc.callbacks.append(cb)
    try:
        for _ in range(10 * gc.get_threshold()[0]):
            a = []
            a.append(a)                      # a cycle: only the cyclic collector frees it
        assert seen == []
        assert rp.collect_young() > 0
        assert "start" in seen
    finally:
        gc.callbacks.remove(cb)


def test_environment_hand_over(tmp_path):
    assert rp.from_environment({}) is None
    prof, role = rp.from_environment({rp.PROFILE_ENV: "planner"})
    assert role == "planner" and prof.priority["planner"] >= 1
    f = tmp_path / "rt.yaml"
    f.write_text("profile: {priority: {planner: 7}, cpu: {}}\n")
    prof, role = rp.from_environment({rp.PROFILE_ENV: f"planner:{f}"})
    assert prof.priority == {"planner": 7} and prof.cpu == {}


@pytest.mark.parametrize("bad, key", [({"priority": {"control": 0}}, "profile"),
                                      ({"priority": {"control": 100}}, "profile"),
                                      ({"cpu": {"control": "one"}}, "profile.cpu.control"),
                                      ({"lock_memory": "yes"}, "profile.lock_memory"),
                                      ({"prio": 3}, "profile.prio")])
def test_bad_profile_is_refused_naming_the_key(bad, key):
    with pytest.raises(ConfigError) as err:
        from_mapping(rp.RealtimeProfile, bad, "profile")
    assert err.value.key == key


def test_cpu_index_resolution():
    assert rp.resolve_cpu(-1, {0, 1}) == 1 and rp.resolve_cpu(0, {0, 1}) == 0
    assert rp.resolve_cpu(2, {0, 1}) is None and rp.resolve_cpu(-3, {0, 1}) is None


# --- the throttled log call (ehm.realtime.throttle) ----------------------------------------------------------
class _Logger:
    def __init__(self):
        self.lines = []

    def info(self, m):
        self.lines.append(("info", m))

    def warn(self, m):
        self.lines.append(("warn", m))

    def error(self, m):
        self.lines.append(("error", m))


def test_throttled_writes_once_per_period_and_formats_nothing_while_throttled(monkeypatch):
    from ehm.realtime import throttle

    now = [100.0]
    monkeypatch.setattr(throttle.time, "monotonic", lambda: now[0])
    log = _Logger()
    t = throttle.Throttled(log, "warn", 1.0)
    formatted = []

    def text():
        formatted.append(1)
        return "late"
    assert t(text) is True
    for _ in range(1000):
        now[0] += 0.0005                   # 0.5 s of 1 kHz calls
        assert t(text) is False
    assert log.lines == [("warn", "late")] and len(formatted) == 1 and t.suppressed == 1000
    now[0] += 0.6
    assert t("again") and log.lines[-1] == ("warn", "again")
    once = throttle.Throttled(log, "info", float("inf"))
    assert once("first") and not once("second")


def test_throttled_refuses_an_unknown_severity():
    from ehm.realtime.throttle import Throttled

    with pytest.raises(ValueError, match="severity"):
        Throttled(_Logger(), "fatal", 1.0)
