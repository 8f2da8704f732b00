"""Bridge + simulated ECU on one virtual bus, synthetic clock (exact timing, load-independent).

Every fault ends with neutral valve frames within one command timeout (stuck: within the stuck time, which
is the detection window by definition) and a diagnostic that names it; the ECU goes neutral on its own
when the bridge's heartbeat stops.
"""

from __future__ import annotations

import can
from can.interfaces.virtual import VirtualBus
import numpy as np
import pytest

from ehm.hardware.ecu import Fault
from ehm.hardware.link import CAN_ERR_BUSOFF, CAN_ERR_CRTL, CAN_ERR_RESTARTED
from ehm.hardware.safety import BridgeState
from conftest import ARM_SCENARIO

U = 0.3


def enabled_rig(make_rig, **kw):
    rig = make_rig(**kw)
    rig.command = ([U], "spool")
    rig.run_until(lambda: rig.bridge.valves_live, 0.3)
    return rig


def neutral_time(rig, t_fault, timeout):
    """Time from ``t_fault`` until the bridge sends neutral frames (its valves no longer live)."""
    rig.run_until(lambda: rig.t >= t_fault, t_fault + 1.0)
    return rig.run_until(lambda: not rig.bridge.valves_live and rig.bridge.neutral_sent(), timeout)


def messages(rig):
    return [str(d) for d in rig.bridge.diagnostics()]


def test_bus_is_transparent_and_the_plant_moves(make_rig):
    rig = enabled_rig(make_rig)
    t0 = rig.t
    x0 = rig.bridge.measurement().position[0]
    rig.run(0.5)
    # the ECU meters the commanded opening: deadband compensation and its inverse cancel (0.1 mA resolution)
    assert rig.ecu.openings[0] == pytest.approx(U, abs=0.05 / 900 + 1e-12)
    # every decoded sample equals a value the ECU sent (quantised to the DBC resolution)
    # (matched by time stamp: the bridge opened its bus after the ECU's first frames went out)
    sent = {round(t, 6): v for (t, name, v) in rig.ecu.log if name == "Position_Cylinder"}
    got = [s for s in rig.bridge.samples if s.frame == "Position_Cylinder"]
    assert len(got) > 500 and len(sent) - len(got) <= 1
    cyl = rig.config.cylinder("cylinder")
    for s in got:
        v = sent[round(s.stamp, 6)]
        assert s.measurement.position[0] == pytest.approx(cyl.position.to_si(round(v["Position"], 3)), abs=1e-9)
        assert s.measurement.velocity[0] == pytest.approx(cyl.velocity.to_si(round(v["Velocity"], 1)), abs=1e-9)
    # the plant moved out, and the measured velocity integrates to the position change (1 % + 0.1 mm)
    m = rig.bridge.measurement()
    vel = np.array([s.measurement.velocity[0] for s in got if s.stamp >= t0])
    assert m.position[0] - x0 > 0.02
    assert np.sum(vel) * rig.dt == pytest.approx(m.position[0] - x0, rel=0.01, abs=1e-4)
    # the decoded position is the plant's, one frame (1 ms) late at most
    true = rig.ecu.plant.true_state()
    assert abs(m.position[0] - true.position) <= abs(true.velocity) * 0.001 + 1e-6
    assert m.head_pressure[0] == pytest.approx(true.head_pressure, abs=600.0)
    assert m.supply_pressure == pytest.approx(1.0e7, abs=600.0)


@pytest.mark.parametrize("fault, text", [
    ("corrupt_checksum:Position_Cylinder", "Position_Cylinder rejected: checksum"),
    ("corrupt_checksum:ECU_Status", "ECU_Status rejected: checksum"),
    ("repeat_counter:Pressure_Cylinder", "Pressure_Cylinder rejected: counter repeated"),
    ("drop:Pressure_Cylinder", "Pressure_Cylinder late"),
    ("drop:ECU_Status", "ECU_Status late"),
    ("error_code:cylinder.head_pressure", "cylinder head_pressure sensor reports Error"),
    ("error_code:cylinder.velocity", "cylinder velocity sensor reports Error"),
    ("saturate:cylinder.rod_pressure", "cylinder rod_pressure 6.3533e+07 out of range"),
    ("saturate:system.supply_pressure", "system supply_pressure 6.3533e+07 out of range"),
    ("stop:all", "late"),                                   # the ECU dies
])
def test_fault_gives_neutral_within_one_command_timeout(make_rig, fault, text):
    t_fault = 0.4
    rig = enabled_rig(make_rig, faults=[Fault.parse(f"{fault}@{t_fault}")])
    dt = neutral_time(rig, t_fault, 1.0)
    assert dt <= rig.config.timeouts.command
    assert rig.bridge.state == BridgeState.FAULT
    assert any(text in m for m in messages(rig)), messages(rig)
    rig.run(0.05)
    if fault != "stop:all":       # the ECU got the neutral frames (and the heartbeat says FAULT)
        assert rig.ecu.openings[0] == 0.0
    assert rig.bridge.neutral_sent()


def test_stuck_position_sensor(make_rig):
    rig = enabled_rig(make_rig, faults=[Fault.parse("stuck:cylinder.position@0.4")])
    dt = neutral_time(rig, 0.4, 1.0)
    # detection needs stuck_time of motion without a count (definition); then neutral in the same tick
    assert dt == pytest.approx(rig.config.safety.stuck_time, abs=2 * rig.dt)
    assert any("position sensor stuck" in m for m in messages(rig))


def test_machine_estop_input(make_rig):
    rig = enabled_rig(make_rig, faults=[Fault.parse("estop:input@0.4-0.6")])
    dt = neutral_time(rig, 0.4, 0.2)
    assert dt <= rig.config.timeouts.ecu_status   # one status frame
    assert rig.bridge.state == BridgeState.ESTOP
    assert any("e-stop" in m for m in messages(rig))
    rig.run_until(lambda: rig.bridge.valves_live, 0.5)     # released: enabling again through the checks
    assert rig.t >= 0.6 + rig.config.safety.enable_delay


def test_bridge_estop(make_rig):
    rig = enabled_rig(make_rig)
    rig.bridge.set_estop(True)
    rig.step()
    assert not rig.bridge.valves_live and rig.bridge.neutral_sent() and rig.bridge.state == BridgeState.ESTOP
    rig.run(0.02)
    assert rig.ecu.openings[0] == 0.0 and rig.ecu.state == "READY"
    rig.bridge.set_estop(False)
    rig.run_until(lambda: rig.bridge.valves_live, 0.2)


def test_command_timeout_neutral_then_resume(make_rig):
    rig = enabled_rig(make_rig)
    rig.command = None
    dt = rig.run_until(lambda: not rig.bridge.valves_live, 0.2)
    assert dt == pytest.approx(rig.config.timeouts.command, abs=2 * rig.dt)
    assert rig.bridge.neutral_sent() and rig.bridge.state == BridgeState.ENABLED
    assert any("no valid valve command" in m for m in messages(rig))
    rig.command = ([U], "spool")
    rig.run_until(lambda: rig.bridge.valves_live, 0.01)


@pytest.mark.parametrize("names, values, mode, text", [
    (["cylinder"], [0.1], "flow", "mode 'flow'"),
    (["boom"], [0.1], "spool", "must be the sections"),
    (["cylinder"], [float("nan")], "spool", "finite"),
    (["cylinder"], [0.1, 0.2], "spool", "2 values for 1 names"),
])
def test_bad_commands_are_refused_and_do_not_refresh_the_timeout(make_rig, names, values, mode, text):
    rig = enabled_rig(make_rig)
    rig.command = None
    n = int(round(rig.config.timeouts.command / rig.dt)) + 2
    for _ in range(n):
        with pytest.raises(ValueError, match=text):
            rig.bridge.set_command(names, values, mode, rig.t)
        rig.step()
    assert not rig.bridge.valves_live and rig.bridge.neutral_sent()
    assert rig.bridge.safety.commands_rejected == n
    assert text in rig.bridge.safety.last_rejected_command


def test_ecu_goes_neutral_when_the_heartbeat_stops(make_rig):
    rig = enabled_rig(make_rig)
    rig.run(0.05)
    assert rig.ecu.openings[0] == pytest.approx(U, abs=1e-3)
    t0 = rig.t
    while rig.ecu.openings[0] != 0.0:       # the bridge process is gone: only the ECU steps
        rig.t += rig.dt
        rig.ecu.step(rig.t)
    assert rig.t - t0 <= rig.config.timeouts.heartbeat + rig.dt
    assert rig.ecu.state == "HEARTBEAT_LOST"


def test_bus_closed_under_the_bridge_reconnects(make_rig):
    rig = enabled_rig(make_rig)
    rig.bridge.link.bus.shutdown()         # the bus goes away under the bridge
    rig.step()
    assert rig.bridge.state == BridgeState.BUS_OFF and not rig.bridge.valves_live
    assert any("bus closed" in m for m in messages(rig))
    t0 = rig.t
    rig.run_until(lambda: rig.ecu.openings[0] == 0.0, 0.2)
    assert rig.t - t0 <= rig.config.timeouts.heartbeat + rig.dt      # the ECU's watchdog
    rig.run_until(lambda: rig.bridge.link.is_open, rig.config.timeouts.reconnect + 0.01)
    assert rig.bridge.link.reconnects == 1
    rig.run(0.1)
    assert rig.bridge.state == BridgeState.FAULT            # latched: it was lost while enabled
    ok, why = rig.bridge.reset(rig.t)
    assert ok, why
    rig.run_until(lambda: rig.bridge.valves_live, 0.2)
    rig.run(0.05)
    assert rig.ecu.openings[0] == pytest.approx(U, abs=1e-3)


def _inject(rig, arbitration_id, data=b""):
    bus = can.Bus(interface="virtual", channel=rig.config.bus.channel, preserve_timestamps=True)
    try:
        bus.send(can.Message(arbitration_id=arbitration_id, is_error_frame=True, is_extended_id=False,
                             data=data, timestamp=rig.t))
    finally:
        bus.shutdown()


def test_bus_off_error_frame_and_restart(make_rig):
    rig = enabled_rig(make_rig)
    _inject(rig, CAN_ERR_BUSOFF)
    rig.step()
    assert rig.bridge.state == BridgeState.BUS_OFF and rig.bridge.neutral_sent()
    assert not rig.bridge.valves_live
    _inject(rig, CAN_ERR_RESTARTED)
    rig.run(0.1)
    assert rig.bridge.state == BridgeState.FAULT and "bus_off" in rig.bridge.safety.transitions[-1].reason


def test_error_passive_error_frame(make_rig):
    rig = enabled_rig(make_rig)
    _inject(rig, CAN_ERR_CRTL, bytes([0, 0x20, 0, 0, 0, 0, 0, 0]))
    rig.step()
    assert rig.bridge.state == BridgeState.FAULT and rig.bridge.neutral_sent()
    assert any("error-passive" in m for m in messages(rig))


class PassiveVirtualBus(VirtualBus):
    """A virtual bus whose controller reports error-passive (an interface that implements BusABC.state)."""

    passive = False

    @property
    def state(self):
        return can.BusState.PASSIVE if PassiveVirtualBus.passive else can.BusState.ACTIVE


def test_bus_state_of_interfaces_that_report_it(make_rig):
    PassiveVirtualBus.passive = False
    rig = enabled_rig(make_rig, bus_factory=lambda p: PassiveVirtualBus(p.channel, preserve_timestamps=True))
    PassiveVirtualBus.passive = True
    dt = rig.run_until(lambda: not rig.bridge.valves_live, 0.1)
    assert dt <= 0.011                     # state polled every 10 ms
    assert "error-passive" in rig.bridge.safety.fault_reason
    PassiveVirtualBus.passive = False


def test_ecu_rejects_corrupted_valve_frames(make_rig):
    rig = enabled_rig(make_rig)
    codec = rig.bridge.codec
    rogue = can.Bus(interface="virtual", channel=rig.config.bus.channel, preserve_timestamps=True)
    try:
        for k in range(5):
            rogue.send(codec.message("Valve_Cylinder", {"Enable": 1, "Direction": "B", "Current": 1200.0}, k,
                                     timestamp=rig.t, corrupt_crc=True))
            rig.step()
    finally:
        rogue.shutdown()
    rig.run(0.02)
    assert rig.ecu.rx_errors == 5
    assert rig.ecu.openings[0] == pytest.approx(U, abs=1e-3)     # the forged full-retract never applied
    assert rig.bridge.safety._status["RxErrors"] == 5


def test_deadband_compensation_matters(make_rig):
    # a small opening: 300 + 0.03*900 = 327 mA. The true valve starts at 350 mA -> nothing moves.
    for truth, moves in (({}, True), ({"cylinder": {"current_min": 350.0}}, False)):
        rig = make_rig(can_overrides={"ecu": {"valve_truth": truth}})
        rig.command = ([0.03], "spool")
        rig.run_until(lambda: rig.bridge.valves_live, 0.3)
        x0 = rig.ecu.plant.true_state().position
        rig.run(0.3)
        dx = rig.ecu.plant.true_state().position - x0
        assert (dx > 1e-3) == moves, dx


def test_arm_over_the_bus_in_flow_mode(make_rig):
    rig = make_rig(scenario=ARM_SCENARIO)
    q = [1.0e-4, -0.8e-4, 0.6e-4]          # boom out, arm in (its section is wired with sign -1), tilt out
    rig.command = (q, "flow")
    rig.run_until(lambda: rig.bridge.valves_live, 0.5)
    x0 = rig.ecu.plant.true_state().position.copy()
    rig.run(0.4)
    # the plant gets the commanded flows (0.1 mA of 500 mA: 2e-4 relative)
    assert np.allclose(rig.ecu.plant_command(), q, rtol=3e-4)
    arm_frame = [h for h in rig.bridge.setpoints]
    assert arm_frame[1].direction == "A"    # retracting the arm energises A on the sign -1 section
    dx = rig.ecu.plant.true_state().position - x0
    assert np.all(np.sign(dx) == np.sign(q)) and np.all(np.abs(dx) > 1e-3)
    m = rig.bridge.measurement()
    assert np.all(np.isfinite(m.head_pressure)) and np.isfinite(m.load_sensing_pressure)
