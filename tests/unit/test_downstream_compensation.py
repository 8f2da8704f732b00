"""Seed §4.2's downstream-compensator form: the plant's post-compensated (flow-sharing) LS circuit and the
lightweight controller's velocity valve input (``compensation: downstream``).

Oracles: with downstream compensators every meter-in edge sees the same drop, so the flow is set by the spool
(Q = v_cmd·A) whatever the section's load pressure while the pump holds its margin; under pump saturation all
flows shrink by one common factor (flow sharing), unlike the upstream circuit, which serves the lightest load
first. The closed loop with the lightweight law then tracks a ramp with zero steady-state error (type-1 loop
with velocity feed-forward on a velocity-source plant). The compiled kernel gives the same bits as the Python
model for the downstream branch too. Everything runs in lockstep here; the real-time path runs the same plant
and controller objects (command mode "velocity" is carried by the ValveCommand's mode string, checked by the
actuation node), see tests/integration/test_graph.py for the lockstep graph of the arm case.
"""

import dataclasses
import math

import numpy as np
import pytest

import ehm.config as cfg
from ehm.control.flow import LightweightController
from ehm.plant import LoadSensingParams, WorkingArmPlant
from ehm.plant.load_sensing import LoadSensingCircuit
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping
from ehm.signals import CylinderMeasurement, Reference

from test_load_sensing import StandInMasses  # the stand-in mechanics (one mass per cylinder)

CONFIG = cfg.CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml"
SCEN = cfg.CONFIG_DIR / "scenarios"
DT = 1e-3


@pytest.fixture(scope="module")
def down():
    p = cfg.load(LoadSensingParams, CONFIG, section="hydraulics")
    secs = tuple(dataclasses.replace(s, leakage=0.0) for s in p.sections)  # exact flow balances
    return dataclasses.replace(p, sections=secs, compensator=dataclasses.replace(p.compensator, kind="downstream"),
                               backend="python")


def _plant(params, weights, x0=(0.1, 0.1, 0.1)):
    plant = WorkingArmPlant(params, StandInMasses((300.0, 200.0, 100.0), weights))
    plant.reset(list(x0))
    return plant


def _run(plant, cmd, seconds):
    for _ in range(int(round(seconds / DT))):
        plant.step(np.asarray(cmd, dtype=float), DT)
    return plant.true_state()


def test_command_mode_follows_the_compensator_kind(down):
    up = dataclasses.replace(down, compensator=dataclasses.replace(down.compensator, kind="upstream"))
    assert _plant(down, (1000.0, 1000.0, 500.0)).command_mode == "velocity"
    assert _plant(up, (1000.0, 1000.0, 500.0)).command_mode == "flow"
    with pytest.raises(ValueError, match="compensator kind"):
        dataclasses.replace(down.compensator, kind="sideways")
    with pytest.raises(ValueError, match="pressure_drop < pump.margin"):   # no margin: the flow is not load-free
        dataclasses.replace(down, compensator=dataclasses.replace(down.compensator, pressure_drop=2.5e6))


# the boom's load pressure from 0.2 MPa to 13 MPa: across the compensator's range (p_load + margin < cut-off)
@pytest.mark.parametrize("weight", [1000.0, 12000.0, 65000.0])
def test_velocity_independent_of_load_within_the_margin(down, weight):
    v_cmd = 0.04
    plant = _plant(down, (weight, 2000.0, 1000.0))
    s = _run(plant, [v_cmd, 0.0, 0.0], 2.0)   # the meter-out back pressure settles with τ ≈ 0.2 s
    assert s.velocity[0] == pytest.approx(v_cmd, rel=2e-3)
    assert s.head_flow[0] == pytest.approx(v_cmd * plant.dynamics.cylinders[0].head_area, rel=2e-3)
    assert s.supply_pressure == pytest.approx(s.load_sensing_pressure + down.pump.margin, rel=1e-3)
    assert s.supply_pressure < down.pump.max_pressure


def test_light_section_keeps_its_velocity_beside_a_heavy_one(down):
    """Both extend; the light section's compensator throttles the difference to the heavy load."""
    plant = _plant(down, (60000.0, 500.0, 500.0))
    s = _run(plant, [0.03, -0.05, 0.0], 2.0)
    assert s.velocity[0] == pytest.approx(0.03, rel=2e-3)
    assert s.velocity[1] == pytest.approx(-0.05, rel=2e-3)
    assert s.load_sensing_pressure == pytest.approx(s.head_pressure[0], rel=1e-6)


def test_pump_saturation_shares_the_flow_in_proportion(down):
    """Pump at 4e-4 m³/s for two sections asking 2.6e-4 m³/s each: both get the same fraction (0.77), and the
    heavier is not starved (the upstream circuit gives the light one all it asks, tests/unit/test_load_sensing)."""
    q_max = 4.0e-4
    p = dataclasses.replace(down, pump=dataclasses.replace(down.pump, max_flow=q_max))
    cyl = StandInMasses((1, 1, 1), (0, 0, 0)).cylinders
    weights = (9.0e6 * cyl[0].head_area, 0.3e6 * cyl[1].head_area, 1000.0)
    plant = _plant(p, weights)
    q_cmd = 2.6e-4
    v_cmd = [q_cmd / cyl[0].head_area, q_cmd / cyl[1].head_area, 0.0]
    s = _run(plant, v_cmd, 2.0)
    share = [s.velocity[i] / v_cmd[i] for i in (0, 1)]
    assert s.pump_flow == pytest.approx(q_max, rel=1e-6)
    assert share[0] == pytest.approx(share[1], rel=5e-3)
    assert share[0] == pytest.approx(q_max / (2 * q_cmd), rel=1e-2)


def test_velocity_command_maps_through_the_direction_area(down):
    c = LoadSensingCircuit(down, StandInMasses((1, 1, 1), (0, 0, 0)).cylinders)
    cyl, sec = c.cylinders, down.sections
    u = c.spool_commands_velocity([0.05, -0.05, 0.0])
    assert u[0] == pytest.approx(0.05 * cyl[0].head_area / sec[0].nominal_flow_head)
    assert u[1] == pytest.approx(-0.05 * cyl[1].rod_area / sec[1].nominal_flow_rod)
    assert u[2] == 0.0
    assert c.spool_commands_velocity([5.0, -5.0, 0.0])[:2] == (1.0, -1.0)   # clipped at full opening


def test_compiled_kernel_same_bits_downstream(down):
    from ehm.plant.arm_dynamics import WorkingArmDynamics
    from ehm.sim.build import build_arm_dynamics

    sc = scenario_from_mapping(expand_variants(load_scenario_mapping(SCEN / "arm_square_downstream.yaml"))
                               ["C1_downstream"])
    dyn = build_arm_dynamics(sc.plant)
    assert isinstance(dyn, WorkingArmDynamics)
    py = WorkingArmPlant(dataclasses.replace(down, backend="python"), dyn, seed=3)
    nb = WorkingArmPlant(dataclasses.replace(down, backend="numba"), dyn, seed=3)
    start = [0.2, 0.2, 0.15]
    py.reset(start)
    nb.reset(start)
    saturated = False
    for k in range(1500):   # velocities up to 1.3× the sections' rating together: the pump saturates
        t = k * DT
        u = (0.12 * math.sin(2 * math.pi * 0.7 * t), -0.15 * math.sin(2 * math.pi * 0.9 * t + 0.3),
             0.1 * math.copysign(1.0, math.sin(2 * math.pi * 0.4 * t)))
        py.step(u, DT)
        nb.step(u, DT)
        assert py.state == nb.state, f"states differ at step {k}"
        if k % 25 == 0:
            a, b = py.true_state(), nb.true_state()
            for f in dataclasses.fields(a):
                assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), (k, f.name)
            saturated |= a.pump_flow >= down.pump.max_flow * (1 - 1e-9)
    assert saturated


# ------------------------------------------------------------------------------------------ controller
def _lw(**over):
    data = cfg.load_yaml(cfg.CONFIG_DIR / "control" / "lightweight.yaml")["lightweight"]
    return LightweightController.from_mapping(deep_merge(data, over), ["boom", "arm", "tilt"])


def _meas(x, v, p1=(5e6,) * 3, p2=(2e6,) * 3):
    return CylinderMeasurement(position=np.asarray(x, float), velocity=np.asarray(v, float),
                               head_pressure=np.asarray(p1, float), rod_pressure=np.asarray(p2, float))


def test_downstream_mode_sends_the_4_15_velocity():
    """Pressure feedback off: the command is exactly v = ẋ_r + k_p·e + k_v·(ẋ_r − ẋ_f) [m/s]."""
    c = _lw(compensation="downstream", pressure_damping=0.0)
    up = _lw(pressure_damping=0.0)
    assert (c.mode, up.mode) == ("velocity", "flow")
    ref = Reference(np.array([0.10, 0.20, 0.15]), np.array([0.02, -0.03, 0.0]), np.zeros(3))
    meas = _meas([0.099, 0.2005, 0.15], [0.02, -0.03, 0.0])
    c.reset(meas)
    up.reset(meas)
    out, out_up = c.update(ref, meas, DT), up.update(ref, meas, DT)
    p = c.params
    v = ref.velocity + p.kp * (ref.position - meas.position)   # ẋ_f = ẋ = ẋ_r: no k_v term
    assert out.ok and out.mode == "velocity"
    assert np.allclose(out.command, v, rtol=0, atol=1e-15)
    areas = [p.cylinders[n].head_area if ref.velocity[i] >= 0 else p.cylinders[n].rod_area
             for i, n in enumerate(c.names)]
    assert np.allclose(out_up.command, v * np.array(areas), rtol=1e-12)   # the upstream form Q = v·A (4.16)


def test_downstream_mode_clips_at_the_section_rating():
    c = _lw(compensation="downstream", pressure_damping=0.0)
    ref = Reference(np.array([0.4, 0.0, 0.15]), np.zeros(3), np.zeros(3))
    meas = _meas([0.0, 0.39, 0.15], [0.0, 0.0, 0.0])
    out = c.update(ref, meas, DT)
    m = c.params.cylinders
    assert out.saturated[0] and out.command[0] == pytest.approx(m["boom"].flow_limit / m["boom"].head_area)
    assert out.saturated[1] and out.command[1] == pytest.approx(-m["arm"].flow_limit / m["arm"].rod_area)
    assert not out.saturated[2] and out.command[2] == 0.0
    with pytest.raises(cfg.ConfigError, match="compensation"):
        _lw(compensation="midstream")


def test_closed_loop_tracks_a_ramp_with_zero_steady_state_error(down):
    """Lightweight law (shipped gains, pressure feedback on) on the downstream stand-in plant: after a 3 s
    ramp at 0.03 m/s the error is below 0.05 mm (the type-1 loop's ramp error is 0; what remains is the
    friction/filter transient, decaying with k_p = 4 1/s)."""
    plant = _plant(down, (8000.0, 3000.0, 1000.0))
    c = _lw(compensation="downstream")
    x0 = np.array([0.1, 0.1, 0.1])
    v_r = np.array([0.03, -0.02, 0.025])
    c.reset(plant.measure())
    for k in range(4000):
        t = k * DT
        ref = Reference(x0 + v_r * t, v_r, np.zeros(3))
        out = c.update(ref, plant.measure(), DT)
        assert out.ok
        plant.step(out.command, DT)
    err = plant.true_state().position - (x0 + v_r * 4000 * DT)
    assert np.all(np.abs(err) < 5e-5), err


def test_arm_square_downstream_scenario_tracks_and_a_flow_controller_is_refused():
    """The config variant: C1 RMS(x − x_p) ≤ 0.5 mm per cylinder over the first two legs (7 s), as the
    upstream case; the upstream controller (flow in m³/s) on the velocity plant is a config error."""
    from ehm.analysis.metrics import cylinder_metrics
    from ehm.sim.loop import ClosedLoop, run_scenario

    data = deep_merge(load_scenario_mapping(SCEN / "arm_square_downstream.yaml"), {"duration": 7.0})
    runs = expand_variants(data)
    rd = run_scenario(scenario_from_mapping(runs["C1_downstream"]))
    for name, m in cylinder_metrics(rd).items():
        assert m["rms_x_minus_xp"] <= 0.5e-3, (name, m["rms_x_minus_xp"])
    wrong = deep_merge(runs["C1_downstream"], {"controller": {"overrides": {"compensation": "upstream"}}})
    with pytest.raises(cfg.ConfigError, match="plant takes 'velocity'"):
        ClosedLoop(scenario_from_mapping(wrong))
