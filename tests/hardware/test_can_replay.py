"""A CAN log recorded by the bridge (python-can formats) replayed into the decoder gives the live samples."""

from __future__ import annotations

import can
import numpy as np
import pytest

from ehm.hardware.ecu import Fault
from ehm.hardware.replay import replay_log


def _same(a, b, stamp_tol):
    assert a.frame == b.frame
    assert abs(a.stamp - b.stamp) <= stamp_tol
    assert a.valid == b.valid
    for f in ("position", "velocity", "head_pressure", "rod_pressure", "head_flow", "rod_flow"):
        np.testing.assert_array_equal(getattr(a.measurement, f), getattr(b.measurement, f))
    for f in ("supply_pressure", "load_sensing_pressure", "pump_flow", "tank_pressure"):
        x, y = getattr(a.measurement, f), getattr(b.measurement, f)
        assert (x == y) or (np.isnan(x) and np.isnan(y))


@pytest.mark.parametrize("suffix, stamp_tol", [(".log", 1e-6), (".blf", 1e-6), (".asc", 1e-6)])
def test_replayed_log_gives_the_live_samples(make_rig, tmp_path, suffix, stamp_tol):
    # a run with motion and a corrupted stretch, so that the replay must reject the same frames
    rig = make_rig(faults=[Fault.parse("corrupt_checksum:Position_Cylinder@0.30-0.31")],
                   can_overrides={"safety": {"latch_faults": False}})
    path = tmp_path / f"rig{suffix}"
    logger = can.Logger(str(path))
    rig.bridge.link.listeners.append(logger)
    rig.command = ([0.25], "spool")
    rig.run(0.6)
    rig.bridge.link.listeners.remove(logger)
    logger.stop()
    live = list(rig.bridge.samples)
    samples, rejected = replay_log(path, rig.config, [g.head_area for g in rig.geometry],
                                   [g.rod_area for g in rig.geometry])
    assert rejected.get("checksum", 0) == 10          # 10 ms of 1 kHz frames
    assert len(samples) == len(live) > 1000
    for a, b in zip(samples, live):
        _same(a, b, stamp_tol)
    x = [s.measurement.position[0] for s in live if s.valid]
    assert x[-1] - x[0] > 0.01                         # the plant moved in the log
