"""The plant's true θ(t) for /ehm/controller_state (ehm.sim.truth) against ehm.analysis.truth and the
machine files: the rig as built differs from the controllers' data sheet by the documented amounts."""

import numpy as np
import pytest

from ehm.analysis.truth import true_theta
from ehm.config import load_yaml
from ehm.sim import build
from ehm.sim.scenario import expand_variants, load_scenario_mapping, scenario_from_mapping
from ehm.sim.truth import TrueParameters


def _case2(variant="C1", path="config/scenarios/case2_disturbance.yaml"):
    return scenario_from_mapping(expand_variants(load_scenario_mapping(path))[variant])


def test_true_theta_of_case2_steps_with_the_force_and_matches_the_analysis_helper():
    sc = _case2()
    tp = TrueParameters(sc)
    assert tp.known
    plant = build.plant_mapping(sc.plant)
    kq = sc.controller.params()["cylinders"]["cylinder"]["flow_gain_head"]
    for t in (0.0, 1.999, 2.0, 5.0):
        ref = true_theta(plant, t, list(sc.plant.force_profile), kq)
        np.testing.assert_allclose(tp.at(t), ref, rtol=1e-12)
    step = (tp.at(2.5)[0, 3] - tp.at(1.5)[0, 3]) / tp.at(1.5)[0, 0]
    assert step == pytest.approx(1000.0, rel=1e-9)
    # θ7 = βe·k_v: the valve as built meters 20 % less than its data sheet
    assert tp.at(0.0)[0, 6] / tp.at(0.0)[0, 4] == pytest.approx(0.8, rel=1e-3)


def test_as_built_rig_differs_from_the_data_sheet_by_15_to_40_percent():
    sheet = load_yaml("config/machine/single_cylinder.yaml")["plant"]
    built = load_yaml("config/machine/single_cylinder_as_built.yaml")["plant"]
    rel = {k: abs(built[k] / sheet[k] - 1.0) for k in ("mass", "bulk_modulus", "viscous_friction",
                                                         "coulomb_friction", "leakage")}
    rel["kq"] = abs(built["valve"]["kq1"] / sheet["valve"]["kq1"] - 1.0)
    assert all(0.15 <= v <= 0.40 + 1e-9 for v in rel.values()), rel
    # the controller's nominal model is the data sheet, not the rig it runs against
    arc = load_yaml("config/control/arc.yaml")["arc"]["cylinders"]["cylinder"]
    assert 1.0 / arc["theta_initial"][0] == pytest.approx(sheet["mass"], rel=1e-4)
    assert arc["flow_gain_head"] == sheet["valve"]["kq1"]
    assert _case2().plant.machine.endswith("single_cylinder_as_built.yaml")
    ref = _case2("C1_exact", "config/scenarios/case2_disturbance_baselines.yaml")
    assert ref.plant.machine.endswith("single_cylinder.yaml")


def test_no_truth_where_the_controller_estimates_nothing():
    sc = _case2("PID", "config/scenarios/case2_disturbance_baselines.yaml")
    assert not TrueParameters(sc).known and TrueParameters(sc).at(1.0) is None
