"""Analysis cores without ROS: the run record, the plant's true θ, which runs are paper cases, and the
figures' file output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from ehm.analysis.report import GENERIC, classify_scenarios, motion_complete
from ehm.analysis.truth import true_load, true_theta, true_theta_of_record
from ehm.config import ConfigError, load_yaml
from ehm.rundata import RunData
from ehm.runrecord import ATTACHMENT, load_record, plant_parameters, run_record
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

ROOT = Path(__file__).resolve().parents[2]
SCEN = ROOT / "config" / "scenarios"


def _runs(name: str) -> dict:
    return expand_variants(load_scenario_mapping(SCEN / f"{name}.yaml"))


def test_true_theta_is_the_seeds_parameter_vector_of_the_plant():
    """θ = [1/m, b_v/m, b_c/m, F_dn/m, βe, βe·C_i] (seed §4.1) from the rig's machine file, with F_dn the
    constant load before Case 2's step and constant load + 1 kN after it."""
    plant = load_yaml(ROOT / "config/machine/single_cylinder.yaml")["plant"]
    profile = [{"kind": "step", "amplitude": 1000.0, "start_time": 2.0}]
    t = np.array([0.0, 1.999, 2.0, 5.0])
    th = true_theta(plant, t, profile)
    m, bv, fc = plant["mass"], plant["viscous_friction"], plant["coulomb_friction"]
    beta, ci, f0 = plant["bulk_modulus"], plant["leakage"], plant["constant_load"]
    np.testing.assert_allclose(th[0], [1 / m, bv / m, fc / m, f0 / m, beta, beta * ci], rtol=1e-15)
    np.testing.assert_allclose(th[:, 3], np.array([f0, f0, f0 + 1000.0, f0 + 1000.0]) / m, rtol=1e-15)
    np.testing.assert_allclose(true_load(plant, t, profile), th[:, 3] / th[:, 0], rtol=1e-12)
    with pytest.raises(ValueError):
        true_theta({**plant, "mass": 0.0}, t)
    with pytest.raises(KeyError):
        true_theta({"mass": 1.0}, t)


def test_true_theta_follows_plant_overrides_and_is_none_for_the_arm():
    """The hook reads the run record's plant mapping, overrides included (a rig that differs from its data
    sheet), and has nothing to say about the arm."""
    mapping = _runs("case2_disturbance")["C1"]
    mapping["plant"]["overrides"] = {"mass": 200.0, "bulk_modulus": 6.0e8}
    rec = run_record("C1", mapping)
    assert rec["resolved"]["plant"]["mass"] == 200.0
    th = true_theta_of_record(rec, np.array([0.0, 3.0]))
    assert th[0, 0] == pytest.approx(1 / 200.0) and th[0, 4] == 6.0e8
    built = load_yaml(ROOT / mapping["plant"]["machine"])["plant"]     # the rig as built
    f0 = built["constant_load"]
    assert th[1, 3] == pytest.approx((f0 + 1000.0) / 200.0)
    # θ7 = βe·k_v with k_v = the plant's kq1 over the controller's data-sheet kq1
    kq = rec["resolved"]["controller"]["cylinders"]["cylinder"]["flow_gain_head"]
    assert th.shape[1] == 7 and th[0, 6] == pytest.approx(6.0e8 * built["valve"]["kq1"] / kq)
    assert true_theta_of_record(run_record("C1", _runs("arm_square")["C1"]), np.zeros(2)) is None
    assert true_theta_of_record(None, np.zeros(2)) is None


def test_run_record_resolves_every_referenced_file_and_names_the_software():
    mapping = _runs("arm_square")["C3"]
    rec = run_record("C3", mapping)
    assert rec["format"] == "ehm.run_record/1" and rec["run"] == "C3" and rec["scenario"] == mapping
    files = rec["resolved"]["files"]
    assert set(files) == {"config/machine/wheel_loader_arm.yaml", "config/machine/wheel_loader_hydraulics.yaml",
                          "config/control/open_loop.yaml"}
    assert files["config/machine/wheel_loader_arm.yaml"] == load_yaml(ROOT / "config/machine/wheel_loader_arm.yaml")
    assert rec["resolved"]["controller"] == load_yaml(ROOT / "config/control/open_loop.yaml")["open_loop"]
    assert "max_flow" in yaml.safe_dump(rec["resolved"]["hydraulics"])
    sw = rec["software"]
    assert sw["ehm"] and sw["python"].startswith("3.11") and "rosbags" in sw["packages"]
    assert sw["git_commit"] is None or len(sw["git_commit"]) == 40
    yaml.safe_load(yaml.safe_dump(rec))   # plain YAML, nothing Python-specific
    bad = dict(mapping, duration=-1.0)
    with pytest.raises(ConfigError, match="duration"):
        run_record("x", bad)


def test_load_record_prefers_the_bag_then_a_scenario_yaml_beside_it(tmp_path):
    from ehm.bag import BagWriter
    from ehm.runrecord import dump

    mapping = _runs("case1_constrained")["case1_constrained"]
    with BagWriter(tmp_path / "run" / "bag") as w:
        w.add_attachment(ATTACHMENT, dump(run_record("case1_constrained", mapping)), "application/yaml")
    (tmp_path / "run" / "scenario.yaml").write_text(yaml.safe_dump({"name": "stale"}))
    rec, src = load_record(tmp_path / "run" / "bag")
    rec_bag_plant = rec["resolved"]["plant"]
    assert src == "bag" and rec["scenario"]["name"] == "case1_constrained"
    machine = load_yaml(ROOT / mapping["plant"]["machine"])["plant"]      # the rig as built
    assert plant_parameters(rec)["mass"] == deep_merge(machine, mapping["plant"].get("overrides", {}))["mass"]

    with BagWriter(tmp_path / "old" / "bag"):
        pass
    (tmp_path / "old" / "scenario.yaml").write_text(yaml.safe_dump(mapping))
    rec, src = load_record(tmp_path / "old" / "bag")
    assert src == "scenario.yaml" and rec["scenario"] == mapping and "resolved" not in rec
    assert plant_parameters(rec) == rec_bag_plant       # from the repository's machine file

    with BagWriter(tmp_path / "none" / "bag"):
        pass
    assert load_record(tmp_path / "none" / "bag") == (None, "none")


def test_only_the_paper_scenarios_are_paper_cases():
    c1 = _runs("case1_constrained")["case1_constrained"]
    c2 = _runs("case2_disturbance")
    arm = _runs("arm_square")
    assert classify_scenarios([c1]) == ("constrained", "")
    assert classify_scenarios([c2["C1"], c2["C2"]]) == ("disturbance", "")
    assert classify_scenarios([arm["C1"], arm["C3"]]) == ("arm", "")
    for scenarios, why in [([], "no scenario"), ([{}], "no scenario"),
                           ([dict(c1, name="mine")], "not one of the paper's cases"),
                           ([c1, c2["C1"]], "different scenarios"),
                           ([dict(c2["C1"], plant={**c2["C1"]["plant"], "force_profile": []})], "no force step"),
                           ([dict(arm["C1"], name="case1_constrained")], "plant")]:
        case, note = classify_scenarios(scenarios)
        assert case == GENERIC and why in note, (scenarios and scenarios[0].get("name"), note)


def test_motion_complete_needs_the_setpoints_at_rest_at_the_end():
    t = np.arange(0, 3.0, 0.05)
    moving = RunData(names=("c",), t_cmd=t, xd=np.minimum(t, 2.0)[:, None])
    assert motion_complete(moving)
    assert not motion_complete(RunData(names=("c",), t_cmd=t, xd=t[:, None]))
    assert not motion_complete(RunData(names=("c",)))


def test_figures_are_written_in_every_requested_format(tmp_path):
    from ehm.analysis import plots
    from ehm.sim.loop import run_scenario
    from ehm.sim.scenario import scenario_from_mapping

    m = dict(_runs("case2_disturbance")["C1"], duration=0.3)
    rd = run_scenario(scenario_from_mapping(m))
    theta = true_theta(load_yaml(ROOT / "config/machine/single_cylinder.yaml")["plant"], rd.t_ctrl)
    out = plots.fig_parameters([("C1", rd)], tmp_path / "p", (rd.t_ctrl, theta), formats=("png", "svg", "pdf"))
    assert [p.suffix for p in out] == [".png", ".svg", ".pdf"]
    assert all(p.stat().st_size > 5000 for p in out)
    assert out[1].read_text().lstrip().startswith("<?xml") and out[2].read_bytes()[:4] == b"%PDF"
    with pytest.raises(ValueError, match="formats"):
        plots.fig_overview(rd, tmp_path / "o", formats=("jpeg",))
