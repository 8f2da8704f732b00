"""Load-sensing circuit with upstream compensators, tested on a stand-in mechanics (one mass per cylinder).

The stand-in (test code only) has q_i = x_i, unit transmission and m_i·ẍ_i = F_i − W_i with a constant
weight W_i, so flows and pressures can be checked against closed forms independent of the real arm.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import ehm.config as cfg
from ehm.kinematics.geometry import CylinderGeometry
from ehm.plant.arm_plant import WorkingArmPlant
from ehm.plant.load_sensing import LoadSensingCircuit, LoadSensingParams
from ehm.plant.valve import signed_sqrt

CONFIG = cfg.CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml"
DT = 1e-3


class _Kin:
    @staticmethod
    def cylinder_position(i, q):
        return q

    @staticmethod
    def transmission(i, q):
        return 1.0


class StandInMasses:
    """n independent masses [kg] pushed by the cylinders against constant weights [N] (test double)."""

    names = ("boom", "arm", "tilt")

    def __init__(self, masses, weights):
        self.masses = tuple(masses)
        self.weights = tuple(weights)
        self.cylinders = (CylinderGeometry(0.08, 0.045, 0.45), CylinderGeometry(0.063, 0.036, 0.40),
                          CylinderGeometry(0.05, 0.03, 0.30))
        self.kinematics = _Kin()

    def joint_angles(self, x):
        return np.asarray(x, dtype=float)

    def static_cylinder_forces(self, q):
        return np.array(self.weights)

    def forward_dynamics_fast(self, q, qd, f):
        return tuple((f[i] - self.weights[i]) / self.masses[i] for i in range(3))

    def tipping_moment(self, q, qd=None):
        return 0.0


@pytest.fixture(scope="module")
def params():
    p = cfg.load(LoadSensingParams, CONFIG, section="hydraulics")
    secs = tuple(dataclasses.replace(s, leakage=0.0) for s in p.sections)  # exact flow balances
    return dataclasses.replace(p, sections=secs)


def make(params, weights, masses=(300.0, 200.0, 100.0), x0=(0.1, 0.1, 0.1)):
    plant = WorkingArmPlant(params, StandInMasses(masses, weights))
    plant.reset(list(x0))
    return plant


def run(plant, q, seconds):
    for _ in range(int(round(seconds / DT))):
        plant.step(np.asarray(q, dtype=float), DT)


def head_area(plant, i):
    return plant.dynamics.cylinders[i].head_area


# ------------------------------------------------------------------------------------------- statics
def test_reset_holds_the_loads(params):
    plant = make(params, (8000.0, 3000.0, 1000.0))
    run(plant, [0.0, 0.0, 0.0], 0.5)
    s = plant.true_state()
    assert np.allclose(s.position, 0.1, atol=1e-9)
    for i, w in enumerate((8000.0, 3000.0, 1000.0)):
        c = plant.dynamics.cylinders[i]
        assert c.head_area * s.head_pressure[i] - c.rod_area * s.rod_pressure[i] == pytest.approx(w, rel=1e-3)
    assert s.pump_flow == 0.0
    assert s.supply_pressure == pytest.approx(params.tank_pressure + params.pump.margin)


# ------------------------------------------------------------------------------------------- LS margin
@pytest.mark.parametrize("weight", [1000.0, 12000.0])
def test_flow_equals_command_independent_of_load_while_margin_suffices(params, weight):
    q_cmd = 2.0e-4
    plant = make(params, (weight, 2000.0, 1000.0))
    run(plant, [q_cmd, 0.0, 0.0], 2.0)  # the meter-out back pressure settles with τ ≈ 0.2 s
    s = plant.true_state()
    v = s.velocity[0]
    assert v * head_area(plant, 0) == pytest.approx(q_cmd, rel=2e-3)
    assert s.head_flow[0] == pytest.approx(q_cmd, rel=2e-3)
    # the pump holds the margin above the highest load-sensing pressure
    assert s.load_sensing_pressure == pytest.approx(s.head_pressure[0], rel=1e-9)
    assert s.supply_pressure == pytest.approx(s.load_sensing_pressure + params.pump.margin, rel=1e-3)


def test_retract_flow_equals_command(params):
    q_cmd = -1.5e-4
    plant = make(params, (6000.0, 2000.0, 1000.0), x0=(0.1, 0.38, 0.1))
    run(plant, [0.0, q_cmd, 0.0], 2.0)
    assert plant.true_state().position[1] > 0.1  # still moving, not on the end stop
    s = plant.true_state()
    c = plant.dynamics.cylinders[1]
    assert s.velocity[1] * c.rod_area == pytest.approx(q_cmd, rel=2e-3)


def test_flow_falls_back_to_sqrt_law_without_margin(params):
    """A load above p_max − Δp_c: the compensator opens fully, Q = K_in·e·√(p_s − p_load) < command."""
    plant = make(params, (0.98 * params.pump.max_pressure * 0.080 ** 2 * math.pi / 4, 2000.0, 1000.0))
    q_cmd = 2.0e-4
    run(plant, [q_cmd, 0.0, 0.0], 1.0)
    s = plant.true_state()
    sec = params.sections[0]
    e = plant.circuit.spool_commands([q_cmd])[0]
    k_in = sec.nominal_flow_head / math.sqrt(params.compensator.pressure_drop)
    q_expected = k_in * e * signed_sqrt(s.supply_pressure - s.head_pressure[0] - s.compensator_throttle[0],
                                        params.sqrt_regularisation)
    assert s.compensator_throttle[0] < 1.0  # fully open [Pa]
    assert s.supply_pressure == pytest.approx(params.pump.max_pressure, rel=1e-6)
    assert s.head_flow[0] == pytest.approx(q_expected, rel=0.02)
    assert s.head_flow[0] < 0.8 * q_cmd
    assert s.velocity[0] * head_area(plant, 0) == pytest.approx(s.head_flow[0], rel=5e-3)


# ------------------------------------------------------------------------------------------- sharing
@pytest.mark.parametrize("light", [0, 1])
def test_pump_saturation_serves_the_lightest_load_first(params, light):
    q_max = 4.0e-4
    p = dataclasses.replace(params, pump=dataclasses.replace(params.pump, max_flow=q_max))
    heavy = 1 - light
    weights = [0.0, 0.0, 1000.0]
    cyl = StandInMasses((1, 1, 1), (0, 0, 0)).cylinders
    weights[light] = 0.3e6 * cyl[light].head_area   # ~0.3 MPa + meter-out back pressure
    weights[heavy] = 9.0e6 * cyl[heavy].head_area   # ~9 MPa
    plant = make(p, tuple(weights))
    q_cmd = 2.6e-4
    run(plant, [q_cmd, q_cmd, 0.0], 2.0)
    s = plant.true_state()
    areas = [head_area(plant, i) for i in range(3)]
    assert s.pump_flow == pytest.approx(q_max, rel=1e-6)
    assert s.velocity[light] * areas[light] == pytest.approx(q_cmd, rel=5e-3)
    assert s.velocity[heavy] * areas[heavy] == pytest.approx(q_max - q_cmd, rel=2e-2)
    assert s.supply_pressure < s.head_pressure[heavy] + params.compensator.pressure_drop


@given(st.floats(1e-4, 5e-4), st.floats(0.0, 12000.0), st.floats(0.0, 12000.0))
@settings(deadline=None, max_examples=8)
def test_pump_flow_never_exceeds_max_flow(params, q_cmd, w0, w1):
    q_max = 3.0e-4
    p = dataclasses.replace(params, pump=dataclasses.replace(params.pump, max_flow=q_max))
    plant = make(p, (w0, w1, 500.0))
    for _ in range(150):
        plant.step(np.array([q_cmd, q_cmd, q_cmd]), DT)
        s = plant.true_state()
        assert s.pump_flow <= q_max * (1 + 1e-6)
        assert s.supply_pressure <= params.pump.max_pressure * (1 + 1e-9)


# ------------------------------------------------------------------------------------------- bounds
@given(st.lists(st.tuples(st.floats(-6e-4, 6e-4), st.floats(-6e-4, 6e-4), st.integers(1, 120)),
                min_size=2, max_size=8),
       st.floats(-5000.0, 20000.0))
@settings(deadline=None, max_examples=10)
def test_pressures_stay_in_bounds(params, sequence, w0):
    plant = make(params, (w0, 2000.0, 800.0))
    pl = params.pressure_limits
    for a, b, n in sequence:
        for _ in range(n):
            plant.step(np.array([a, b, -a]), DT)
            s = plant.true_state()
            assert np.all(s.head_pressure >= pl.cavitation_pressure) and np.all(s.head_pressure <= pl.relief_pressure)
            assert np.all(s.rod_pressure >= pl.cavitation_pressure) and np.all(s.rod_pressure <= pl.relief_pressure)


# ------------------------------------------------------------------------------------------- mapping, config
def test_spool_command_mapping_inverts_overlap(params):
    secs = list(params.sections)
    secs[0] = dataclasses.replace(secs[0], overlap=0.1)
    p = dataclasses.replace(params, sections=tuple(secs))
    c = LoadSensingCircuit(p, StandInMasses((1, 1, 1), (0, 0, 0)).cylinders)
    u = c.spool_commands([0.5 * secs[0].nominal_flow_head, -0.5 * secs[1].nominal_flow_rod, 0.0])
    assert u[0] == pytest.approx(0.1 + 0.9 * 0.5)
    assert u[1] == pytest.approx(-0.5)
    assert u[2] == 0.0
    assert c.spool_commands([10.0, -10.0, 0.0])[:2] == (1.0, -1.0)


def test_bad_config_and_inputs(params):
    data = cfg.load_yaml(CONFIG)["hydraulics"]
    with pytest.raises(cfg.ConfigError, match="margin"):
        cfg.from_mapping(LoadSensingParams, dict(data, pump=dict(data["pump"], margin=-1.0)), "hydraulics")
    with pytest.raises(cfg.ConfigError, match="hydraulics.compensator.pressure_drop"):
        cfg.from_mapping(LoadSensingParams, dict(data, compensator={"lag": 0.01}), "hydraulics")
    with pytest.raises(ValueError):
        LoadSensingCircuit(params, StandInMasses((1, 1, 1), (0, 0, 0)).cylinders[:2])
    plant = make(params, (1000.0, 1000.0, 1000.0))
    with pytest.raises(ValueError):
        plant.step(np.array([0.0, math.nan, 0.0]), DT)
    with pytest.raises(ValueError):
        plant.step(np.array([0.0, 0.0]), DT)
    with pytest.raises(ValueError):
        plant.reset([0.1, 0.1, 5.0])
