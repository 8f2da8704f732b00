"""The reusable 1 kHz messages carry exactly what the messages built anew do: the states
(ehm.nodes.convert.StateMessages against state_msg, hydraulics_msg) and the controller's outputs
(ControllerMessages against valve_msg, controller_state_msg): the same field values on every call."""

from __future__ import annotations

import numpy as np

from ehm.nodes.convert import (ControllerMessages, StateMessages, controller_state_msg, hydraulics_msg, state_msg,
                               valve_msg)
from ehm.signals import ControlOutput, CylinderMeasurement, Reference

NAMES = ("boom", "bucket")
HEAD = np.array([1.8e-2, 1.1e-2])      # [m²]
ROD = np.array([9.0e-3, 6.0e-3])


def measurement(rng) -> CylinderMeasurement:
    return CylinderMeasurement(position=rng.uniform(0, 1, 2), velocity=rng.normal(0, 0.1, 2),
                               head_pressure=rng.uniform(0, 3e7, 2), rod_pressure=rng.uniform(0, 3e7, 2),
                               head_flow=rng.normal(0, 1e-3, 2), rod_flow=rng.normal(0, 1e-3, 2),
                               supply_pressure=float(rng.uniform(0, 3e7)), tank_pressure=float(rng.uniform(0, 5e5)),
                               pump_flow=float(rng.uniform(0, 1e-3)), load_sensing_pressure=float(rng.uniform(0, 3e7)))


def test_filled_messages_equal_the_built_ones_on_every_call():
    rng = np.random.default_rng(7)
    msgs = StateMessages(NAMES, HEAD, ROD)
    for ns in (0, 999_999_999, 1_000_000_000, 12_345_678_901_234):
        meas = measurement(rng)
        tip = float(rng.normal(0, 1e5))
        js, hs = msgs.fill(ns, meas, tip)
        assert js == state_msg(ns, NAMES, meas, HEAD, ROD)
        assert hs == hydraulics_msg(ns, NAMES, meas, tip)
        assert js is msgs.joint_state and hs is msgs.hydraulics          # the same objects each period
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == (12_345, 678_901_234)


def test_a_changed_measurement_changes_every_field():
    rng = np.random.default_rng(8)
    msgs = StateMessages(NAMES, HEAD, ROD)
    a, b = measurement(rng), measurement(rng)
    js_a = state_msg(1, NAMES, a, HEAD, ROD)
    js, hs = msgs.fill(1, a)
    js, hs = msgs.fill(2, b)
    assert js != js_a and list(js.position) == b.position.tolist() and hs.pump_flow == b.pump_flow
    assert hs.header.stamp.nanosec == 2


def control_output(rng, mode="spool") -> tuple[Reference, ControlOutput]:
    ref = Reference(rng.uniform(0, 1, 2), rng.normal(0, 0.1, 2), rng.normal(0, 1, 2))
    out = ControlOutput(command=rng.uniform(-1, 1, 2), mode=mode, saturated=rng.uniform(0, 1, 2) > 0.5,
                        position_error=rng.normal(0, 1e-3, 2), velocity_error=rng.normal(0, 1e-2, 2),
                        parameter_names=("theta1", "theta4"), parameter_estimates=rng.normal(0, 1, (2, 2)),
                        load_force_estimate=rng.normal(0, 1e3, 2))
    return ref, out


def test_controller_messages_equal_the_built_ones_on_every_call():
    rng = np.random.default_rng(9)
    msgs = ControllerMessages("arc", NAMES)
    for ns, mode, truth in ((0, "spool", None), (1_000_000, "flow", [1.0, 2.0, 3.0, 4.0]), (7_000_000_001, "spool", None)):
        ref, out = control_output(rng, mode)
        valve, state = msgs.valve_command(ns, out), msgs.controller_state(ns, ref, out, truth)
        assert valve == valve_msg(ns, NAMES, out.command, mode)
        assert state == controller_state_msg(ns, "arc", NAMES, ref, out, truth)
        assert valve is msgs.valve and state is msgs.state
    assert list(state.parameter_true) == [] and state.header.stamp.sec == 7      # the last call's, not stale
