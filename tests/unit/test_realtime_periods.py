"""The real-time period model (ehm.realtime.periods): which periods are due, catch-up and skip, and the
statistics against hand-built records whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from ehm.realtime.periods import NO_COMMAND, PeriodClock, PeriodLog, load_stats, period_stats

T = 1_000_000   # 1 ms [ns]


def test_clock_starts_on_the_grid_and_counts_due_periods():
    c = PeriodClock(5 * T + 123, T, max_catch_up=5)
    assert c.t0_ns == 6 * T and c.stamp(3) == 9 * T
    assert c.due(6 * T + 10) == 0
    assert c.due(7 * T) == 1
    c.k = 1
    assert c.due(7 * T + T // 2) == 0
    assert c.due(10 * T + 1) == 3          # behind: three periods due, each stepped on its own


def test_clock_skips_beyond_max_catch_up():
    c = PeriodClock(0, T, max_catch_up=5)
    assert c.due(20 * T) == 5 and c.skipped == 15
    c.k = 5
    assert c.due(20 * T) == 0              # the skipped periods are gone, not owed
    assert c.stamp(5) == 20 * T


def test_bad_clock():
    with pytest.raises(ValueError):
        PeriodClock(0, 0, 5)
    with pytest.raises(ValueError):
        PeriodClock(0, T, 0)


def _record(n, late, fresh_mask, latency):
    log = PeriodLog(n)
    for k in range(1, n + 1):
        stamp = k * T
        cmd = (k - 1) * T if fresh_mask[k - 1] else (k - 3) * T
        log.record(stamp, stamp + late[k - 1], cmd, cmd + latency)
    return log


def test_stats_of_a_known_record(tmp_path):
    n = 1000
    late = np.full(n, 100_000)
    late[10] = 2 * T                       # one period late by 2 ms
    fresh = np.ones(n, bool)
    fresh[20:25] = False                   # five periods with a command three periods old
    log = _record(n, late, fresh, latency=300_000)
    s = period_stats(log.array(), T)
    assert s.periods == n
    assert s.on_time == pytest.approx(0.999) and s.fresh == pytest.approx(0.995)
    assert s.fresh_on_time == pytest.approx(0.994)
    assert s.lateness_ms[0] == pytest.approx(0.1) and s.lateness_ms[3] == pytest.approx(2.0)
    assert s.latency_ms == pytest.approx((0.3, 0.3, 0.3))
    assert s.no_command == 0
    f = tmp_path / "p.npz"
    log.save(f, T, skipped=4)
    s2 = load_stats(f)
    assert s2.fresh_on_time == s.fresh_on_time and s2.skipped == 4


def test_no_command_periods_are_neither_fresh_nor_in_the_latency():
    log = PeriodLog(10)
    for k in range(1, 11):
        if k <= 3:
            log.record(k * T, k * T, NO_COMMAND, NO_COMMAND)
        else:
            log.record(k * T, k * T, (k - 1) * T, (k - 1) * T + 200_000)
    s = period_stats(log.array(), T)
    assert s.no_command == 3 and s.fresh == pytest.approx(0.7) and s.latency_ms[2] == pytest.approx(0.2)
    assert period_stats(log.array(), T, skip_first=3).fresh_on_time == 1.0


def test_log_never_grows_past_its_capacity():
    log = PeriodLog(2)
    for k in range(5):
        log.record(k, k, k, k)
    assert log.n == 2 and log.dropped == 3 and log.array().shape == (2, 4)


def test_plan_gate_holds_a_plan_from_the_future_until_its_time():
    from ehm.realtime.plan_gate import PlanGate

    g = PlanGate()
    assert g.take(1.0) is None
    g.put(1.000, "a")
    g.put(1.010, "b")           # stamped after the next state
    assert g.take(1.005) == (1.000, "a")
    assert g.take(1.006) is None
    g.put(1.005, "old")         # older than the newest: ignored
    assert g.take(1.010) == (1.010, "b")
    g.put(1.020, "c")
    g.put(1.030, "d")
    assert g.take(1.035) == (1.030, "d")   # several due: the newest is in force
