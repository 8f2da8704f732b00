"""Case 1 in real time over CAN (config/scenarios/case1_over_can.yaml: the bridge node and the simulated ECU
in the actuation node's place, started by scripts/run.py's runner) against the direct real-time run of
case 1 (the actuation node's plant), both through the same runner, one after the other.

Targets of issue 18, with their margins:
- tracking: RMS of x − x_p over CAN at most 1.5 × the direct run's. The bus adds at most one sensor frame
  cycle (1 ms) of feedback delay plus one valve frame cycle (1 ms, config/machine/can/single_cylinder_rig.dbc)
  of command delay to a loop whose direct run already lags by about one control period; the ratio leaves
  the rest of the 1.5 × for the wall clock of a shared machine (each run's own stalls).
- freshness: >= 99 % of the 1 kHz periods of the run with fresh sensor data (ehm.hardware.freshness: the
  newest position frame at most one 1 ms cycle + 0.1 ms old at the bridge's update; periods the bridge
  skipped count as stale). This needs the ECU under SCHED_FIFO (measured before: 99.2 % with it, less
  without on a loaded machine): without the permission the test is skipped, not bent.
- the run itself: no node died, the bridge enabled the valves once and never faulted.

Marked ``timing``: scripts/test.sh runs it in its serial phase, beside no other test.
"""

from __future__ import annotations

import pytest

from ehm.hardware.bench import compare_runs
from ehm.hardware.launch import fifo_permitted

pytestmark = [pytest.mark.e2e, pytest.mark.ros, pytest.mark.timing]
FRESH_TARGET = 0.99
RMS_RATIO_TARGET = 1.5


def test_case1_over_can_tracks_like_the_direct_real_time_run(tmp_path):
    ok, why = fifo_permitted(50)
    if not ok:
        pytest.skip(f"the >= 99 % freshness target needs the ECU under SCHED_FIFO: {why}")
    res = compare_runs(tmp_path)
    direct, over = res["direct"], res["can"]
    assert direct["ok"] and over["ok"], res
    timing = over["timing"]["Position_Cylinder"]
    assert timing["periods"] >= 8990, timing                          # the whole 9 s run
    assert timing["fresh"] >= FRESH_TARGET, res
    states = [tr[1] for tr in over["timing"]["transitions"]]
    assert "ENABLED" in states and "FAULT" not in states and "BUS_OFF" not in states[states.index("ENABLED"):], res
    assert res["rms_ratio"] <= RMS_RATIO_TARGET, res
    assert over["max"] < 0.01, res              # case 1's peak |x − x_p| stays in millimetres over the bus
