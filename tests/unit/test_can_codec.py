"""DBC codec (ehm.hardware.codec): the shipped DBCs and mappings, valve currents, sensor round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ehm.config import ConfigError, load_yaml
from ehm.hardware.codec import (DIRECTION_A, DIRECTION_B, DIRECTION_NEUTRAL, FrameCodec, FrameIntake,
                                SensorDecoder, ValveOutput, frame_bits, opening_of_current)
from ehm.hardware.config import can_config_from_mapping, load_can_config
from ehm.sim.scenario import deep_merge

RIG = "config/machine/single_cylinder.yaml"
ARM = "config/machine/wheel_loader_hydraulics.yaml"


def rig_mapping(patch=None):
    return deep_merge(load_yaml(RIG)["can"], patch or {})


@pytest.fixture(scope="module")
def rig():
    return FrameCodec(load_can_config(RIG))


@pytest.fixture(scope="module")
def arm():
    return FrameCodec(load_can_config(ARM))


def test_frame_bits_worst_case():
    # 8-byte standard frame: 135 bits worst case (Davis et al.) + 3 interframe bits
    assert frame_bits(8) == 138
    assert frame_bits(0) == 47 + 8 + 3
    assert frame_bits(8, extended=True) == 8 * 8 + 54 + 13 + (54 + 64 - 1) // 4 + 3


def test_shipped_dbcs_follow_the_layout_and_rates(rig, arm):
    for codec, period in ((rig, 0.001), (arm, 0.002)):
        for name in codec.valve_frames():
            assert codec.frames[name].cycle_time == pytest.approx(period)
        assert codec.frames["Bridge_Heartbeat"].cycle_time == pytest.approx(0.01)
        assert codec.frames["ECU_Status"].senders == ("ECU",)
    assert rig.frames["Position_Cylinder"].cycle_time == pytest.approx(0.001)
    assert arm.frames["Pressure_Boom"].cycle_time == pytest.approx(0.005)
    # documented budget: 38 % (rig) and 45 % (arm) of 1 Mbit/s worst case, below the 60 % limit
    assert rig.bus_load() == pytest.approx(0.383, abs=0.001)
    assert arm.bus_load() == pytest.approx(0.452, abs=0.001)


@pytest.mark.parametrize("patch, key", [
    ({"bus": {"bitrate": 500000}}, "can.bus.max_load"),                 # 77 % at 500 kbit/s
    ({"timeouts": {"sensor": 0.0015}}, "can.timeouts.sensor"),          # < 2 cycles of a 1 ms frame
    ({"timeouts": {"heartbeat": 0.015}}, "can.timeouts.heartbeat"),     # < 2 heartbeat cycles
    ({"heartbeat": "Nope"}, "can.heartbeat"),
    ({"sections": [{"name": "cylinder", "message": "Valve_Cylinder", "current_min": 300.0,
                    "current_max": 3000.0, "ramp_up": 1.0, "ramp_down": 1.0}]}, "can.sections[0].current_max"),
    ({"cylinders": [{**load_yaml(RIG)["can"]["cylinders"][0],
                     "velocity": {"message": "Position_Cylinder", "signal": "Speed", "range": [-1, 1]}}]},
     "can.cylinders[0].velocity"),
])
def test_mapping_errors_name_the_key(patch, key):
    with pytest.raises(ConfigError) as exc:
        FrameCodec(can_config_from_mapping(rig_mapping(patch)))
    assert exc.value.key == key


@pytest.mark.parametrize("patch, text", [
    ({"timeouts": {"sensor": 0.06}}, "must not exceed timeouts.command"),
    ({"command_mode": "flow"}, "needs flow_extend and flow_retract"),
    ({"sections": [{"name": "cylinder", "message": "Valve_Cylinder", "current_min": 300.0, "current_max": 200.0,
                    "ramp_up": 1.0, "ramp_down": 1.0}]}, "current_min < current_max"),
    ({"ecu": {"valve_truth": {"boom": {"current_min": 1.0}}}}, "unknown section"),
    ({"safety": {"stuck_time": 0.0}}, "stuck_time must be > 0"),
])
def test_invalid_mappings(patch, text):
    with pytest.raises(ConfigError, match=text):
        can_config_from_mapping(rig_mapping(patch))


def test_dbc_without_counter_is_refused(tmp_path):
    text = open("config/machine/can/single_cylinder_rig.dbc").read()
    bad = tmp_path / "bad.dbc"
    bad.write_text(text.replace(' SG_ Counter : 8|4@1+ (1,0) [0|15] "" ECU\n SG_ Enable',
                                ' SG_ Enable'))
    with pytest.raises(ConfigError, match="Valve_Cylinder needs the signals Crc and Counter"):
        FrameCodec(can_config_from_mapping(rig_mapping({"dbc": str(bad)})))


# ------------------------------------------------------------------------------------------- valves
def section(**kw):
    base = dict(name="cylinder", message="Valve_Cylinder", sign=1, command_deadband=0.01, current_min=300.0,
                current_max=1200.0, ramp_up=1.0e9, ramp_down=1.0e9)
    base.update(kw)
    return can_config_from_mapping(rig_mapping({"sections": [base]})).sections[0]


@pytest.mark.parametrize("u, direction, current", [
    (0.0, DIRECTION_NEUTRAL, 0.0), (0.005, DIRECTION_NEUTRAL, 0.0), (-0.009, DIRECTION_NEUTRAL, 0.0),
    (0.01, DIRECTION_A, 309.0), (0.5, DIRECTION_A, 750.0), (1.0, DIRECTION_A, 1200.0), (-1.0, DIRECTION_B, 1200.0),
    (3.0, DIRECTION_A, 1200.0), (-0.25, DIRECTION_B, 525.0)])
def test_deadband_compensation_and_current_limits(u, direction, current):
    sp = ValveOutput(section()).update(u, "spool", 1.0)
    assert sp.direction == direction
    assert sp.current == pytest.approx(current)
    assert sp.saturated == (abs(u) > 1.0)


def test_sign_selects_the_solenoid():
    assert ValveOutput(section(sign=-1)).update(0.3, "spool", 1.0).direction == DIRECTION_B
    assert ValveOutput(section(sign=-1)).update(-0.3, "spool", 1.0).direction == DIRECTION_A


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=2, max_size=60), st.floats(1e-4, 5e-3))
def test_ramps_bound_the_current_rate_and_reach_the_target(commands, dt):
    sec = section(ramp_up=2.0e5, ramp_down=1.0e5)
    out = ValveOutput(sec)
    prev = 0.0
    for u in commands:
        sp = out.update(u, "spool", dt)
        e = out.metering
        step = abs(e) - abs(prev)
        if (e > 0) != (prev > 0) and e != 0 and prev != 0:
            pytest.fail("direction changed without passing through neutral")
        assert step <= sec.ramp_up * dt + 1e-9
        assert -step <= sec.ramp_down * dt + 1e-9
        assert sec.current_min <= sp.current <= sec.current_max or sp.current == 0.0
        prev = e
    for _ in range(int(2 * sec.span / (sec.ramp_down * dt)) + 3):   # held long enough: at the target
        sp = out.update(commands[-1], "spool", dt)
    assert out.metering == pytest.approx(out.target(commands[-1], "spool"))


def test_neutral_is_immediate():
    out = ValveOutput(section(ramp_up=1.0e4, ramp_down=1.0e4))
    for _ in range(200):
        out.update(1.0, "spool", 0.001)
    assert out.metering == pytest.approx(900.0)
    sp = out.neutral()
    assert (sp.direction, sp.current, out.metering) == (DIRECTION_NEUTRAL, 0.0, 0.0)


def test_flow_mode_divides_by_the_calibrated_flow(arm):
    boom = arm.config.section("boom")
    out = ValveOutput(boom)
    sp = out.update(2.5e-4, "flow", 1.0)            # half the extending flow
    assert sp.current == pytest.approx(boom.current_min + 0.5 * boom.span)
    sp = out.update(-3.5e-4, "flow", 1.0)           # full retracting flow (ramp through neutral first)
    sp = out.update(-3.5e-4, "flow", 1.0)
    assert sp.current == pytest.approx(boom.current_max) and sp.opening == pytest.approx(-1.0)
    arm_sec = arm.config.section("arm")             # sign -1: extending energises B
    assert ValveOutput(arm_sec).update(1e-4, "flow", 1.0).direction == DIRECTION_B


@settings(max_examples=100, deadline=None)
@given(st.floats(-1.0, 1.0))
def test_current_characteristic_inverts_the_compensation_through_the_bus(rig, u):
    sec = rig.config.section("cylinder")
    out = ValveOutput(sec)
    sp = out.update(u, "spool", 1.0)
    msg = rig.message(sec.message, {"Enable": 1, "Direction": sp.direction, "Current": round(sp.current, 1)}, 0)
    frame = rig.decode(msg)
    assert frame.crc_ok
    back = opening_of_current(sec, frame.values["Direction"], frame.values["Current"])
    expect = 0.0 if abs(u) < sec.command_deadband else u
    assert back == pytest.approx(expect, abs=0.05 / sec.span + 1e-12)   # 0.1 mA resolution, rounded


# ------------------------------------------------------------------------------------------- sensors
@settings(max_examples=100, deadline=None)
@given(x=st.floats(0.0, 0.5), v=st.floats(-1.0, 1.0), p1=st.floats(0.0, 1.6e7), p2=st.floats(0.0, 1.6e7),
       ps=st.floats(0.0, 1.6e7))
def test_sensor_round_trip_within_the_dbc_resolution(rig, x, v, p1, p2, ps):
    cfg = rig.config
    cyl = cfg.cylinder("cylinder")
    dec = SensorDecoder(rig, [3.117e-3], [2.155e-3])
    intake = FrameIntake(rig, rig.sensor_frames(), 2)
    pos = rig.message("Position_Cylinder", {"Position": cyl.position.from_si(x), "Velocity": cyl.velocity.from_si(v)}, 1)
    prs = rig.message("Pressure_Cylinder", {"HeadPressure": cyl.head_pressure.from_si(p1),
                                            "RodPressure": cyl.rod_pressure.from_si(p2),
                                            "SupplyPressure": cfg.supply_pressure.from_si(ps)}, 1)
    for msg in (pos, prs):
        frame, verdict = intake.accept(msg, 0.0)
        assert verdict == "ok"
        dec.apply(frame, 0.0)
    m = dec.measurement()
    assert dec.all_valid()
    assert abs(m.position[0] - x) <= 0.5e-6 + 1e-12          # 1 µm raw resolution
    assert abs(m.velocity[0] - v) <= 0.05e-3 + 1e-12         # 0.1 mm/s
    for got, want in ((m.head_pressure[0], p1), (m.rod_pressure[0], p2), (m.supply_pressure, ps)):
        assert abs(got - want) <= 500.0 + 1e-6               # 0.01 bar
    # derived flows: displacement flows of the measured velocity
    assert m.head_flow[0] == pytest.approx(3.117e-3 * m.velocity[0])
    assert m.pump_flow == pytest.approx(3.117e-3 * m.velocity[0] if m.velocity[0] > 0 else -2.155e-3 * m.velocity[0])


def test_error_codes_and_out_of_range_values_are_implausible(rig):
    cyl = rig.config.cylinder("cylinder")
    dec = SensorDecoder(rig, [3.117e-3], [2.155e-3])
    err = rig.choice_value("Position_Cylinder", "Velocity", "Error")
    frame = rig.decode(rig.message("Position_Cylinder", {"Position": cyl.position.from_si(0.6), "Velocity": err}, 0))
    dec.apply(frame, 0.0)
    assert frame.values["Velocity"] == "Error"
    pos, vel = dec.values[(0, "position")], dec.values[(0, "velocity")]
    assert not pos.plausible and pos.value == pytest.approx(0.6)       # beyond the stroke + 5 mm
    assert not vel.plausible and math.isnan(vel.value)
    m = dec.measurement()
    assert np.isnan(m.position[0]) and np.isnan(m.velocity[0])          # never a silent wrong value


def test_intake_rejects_corruption_length_and_repeats(rig):
    intake = FrameIntake(rig, rig.sensor_frames(), 1)
    ok = rig.message("Position_Cylinder", {"Position": 10.0, "Velocity": 0.0}, 3)
    assert intake.accept(ok, 0)[1] == "ok"
    assert intake.accept(ok, 0)[1] == "counter repeated"
    bad = rig.message("Position_Cylinder", {"Position": 10.0, "Velocity": 0.0}, 4, corrupt_crc=True)
    assert intake.accept(bad, 0)[1] == "checksum"
    short = rig.message("Position_Cylinder", {"Position": 10.0, "Velocity": 0.0}, 4)
    short.data = short.data[:6]
    short.dlc = 6
    assert intake.accept(short, 0)[1] == "length"
    assert intake.accept(rig.message("Position_Cylinder", {"Position": 10.0, "Velocity": 0.0}, 5), 0)[1] == "lost 1"
    assert intake.accept(rig.message("Position_Cylinder", {"Position": 10.0, "Velocity": 0.0}, 9), 0)[1] == \
        "counter wrong sequence"
    st_ = intake.stats["Position_Cylinder"]
    assert (st_.received, st_.crc_errors, st_.counter_errors, st_.lost) == (2, 2, 2, 1)


def test_acquisition_time_is_the_oldest_frames_bus_time_within_the_sensor_timeout():
    """A measurement's time (the CAN bridge's state stamp): the bus timestamp of the oldest of its frames;
    the caller's time where there is none, where it lies in the future, or where it is older than the sensor
    timeout (timestamps not on the wall clock)."""
    from ehm.hardware.codec import SensorValue, acquisition_time

    now, timeout = 1_000.0, 0.02
    fresh = [SensorValue(timestamp=now - 0.0004), SensorValue(timestamp=now - 0.0011), SensorValue()]
    assert acquisition_time(fresh, now, timeout) == now - 0.0011
    assert acquisition_time([SensorValue(), SensorValue()], now, timeout) == now
    assert acquisition_time([SensorValue(timestamp=now + 0.5)], now, timeout) == now          # future
    assert acquisition_time([SensorValue(timestamp=12.5)], now, timeout) == now               # a device's clock
    assert acquisition_time([SensorValue(timestamp=now - timeout)], now, timeout) == now - timeout
