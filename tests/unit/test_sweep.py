"""Property sweep of the offline loop (ehm.sim.sweep): random scenarios, their checks, the parallel runner.

The default run holds a fast 50-scenario sweep (1–2 s scenarios on 2 workers) whose properties are each
asserted in their own test; the 1000-scenario sweep of issue 8 is marked ``slow``.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ehm.config import ConfigError, from_mapping, load_yaml
from ehm.kinematics import load_arm
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import ControllerConfig, resolve_path
from ehm.sim.sweep import (CASE_KINDS, PROPERTY_KEYS, SweepRanges, arm_machine_file, check_run,
                           failure_counts, pressure_bounds, random_scenario, run_one, run_sweep, scenario_of,
                           scenario_rng, summarise)

FAST = SweepRanges(duration=(1.0, 2.0))
FAST_N = 50
FAST_SEED = 20240


def _draw(seed, index, ranges=None, kind=None):
    return random_scenario(scenario_rng(seed, index), index, ranges, kind)


# ------------------------------------------------------------------------------------- the draws

def test_same_seed_and_index_give_the_same_scenario():
    for i in range(6):
        assert _draw(3, i) == _draw(3, i)


def test_different_indices_or_seeds_give_different_scenarios():
    ms = [_draw(3, i) for i in range(6)] + [_draw(4, 0)]
    strip = [{k: v for k, v in m.items() if k not in ("name", "sweep")} for m in ms]
    for a in range(len(strip)):
        for b in range(a + 1, len(strip)):
            assert strip[a] != strip[b]


def test_every_case_kind_is_drawn():
    kinds = {_draw(0, i)["sweep"]["kind"] for i in range(60)}
    assert kinds == set(CASE_KINDS)


@settings(deadline=None, max_examples=25)
@given(seed=st.integers(0, 2**31), index=st.integers(0, 10**6), kind=st.sampled_from(CASE_KINDS))
def test_draws_are_valid_and_inside_their_ranges(seed, index, kind):
    r = SweepRanges()
    m = _draw(seed, index, r, kind)
    sc = scenario_of(m)   # validates (ConfigError otherwise)
    assert sc.plant.kind == kind.split("/")[0] and sc.controller.kind == kind.split("/")[1]
    assert r.duration[0] <= sc.duration <= r.duration[1]
    p = sc.planner
    vr, ar = ((r.cylinder_velocity, r.cylinder_acceleration) if sc.plant.kind == "cylinder"
              else (r.arm_velocity, r.arm_acceleration))
    for lo, hi in ((p.v_min, p.v_max), (p.a_min, p.a_max)):
        assert all(v < 0.0 < w for v, w in zip(lo, hi))
    for v in p.v_min + p.v_max:
        assert vr[0] <= abs(v) <= vr[1]
    for a in p.a_min + p.a_max:
        assert ar[0] <= abs(a) <= ar[1]
    for c in sc.plant.force_profile:
        assert abs(c["amplitude"]) <= r.force_amplitude_max
    rel = 1.0 + 1e-12
    if sc.plant.kind == "cylinder":
        machine = load_yaml(resolve_path(sc.plant.machine))["plant"]
        stroke = machine["geometry"]["stroke"]
        ov = sc.plant.overrides
        for k in ("mass", "bulk_modulus", "viscous_friction", "coulomb_friction", "leakage"):
            assert abs(ov[k] / machine[k] - 1.0) <= r.plant_variation * rel
        assert -9.81 * ov["mass"] * rel <= ov["constant_load"] <= 0.0
        prof = sc.command.profile
        pts = prof["positions"] if prof["kind"] == "point_to_point" else \
            [prof["offset"] - prof["amplitude"], prof["offset"] + prof["amplitude"]]
        for x in list(pts) + list(sc.plant.initial_position):
            assert r.stroke_margin - 1e-12 <= x <= stroke - r.stroke_margin + 1e-12
        base = ControllerConfig(kind=sc.controller.kind).params()["cylinders"]["cylinder"]
        got = sc.controller.params()["cylinders"]["cylinder"]
        keys = (("feedforward_extend", "feedforward_retract") if sc.controller.kind == "pid" else
                ("head_volume_at_zero", "flow_gain_head", "flow_gain_rod"))
        for k in keys:
            assert abs(got[k] / base[k] - 1.0) <= r.mismatch * rel
        if sc.controller.kind != "pid":
            swept = base["rod_area"] * stroke   # the rod-side dead volume is mismatched, not the swept one
            assert abs((got["rod_volume_at_zero"] - swept) / (base["rod_volume_at_zero"] - swept) - 1.0) <= \
                r.mismatch * rel
            assert got["rod_volume_at_zero"] - got["rod_area"] * stroke > 0.0
            th, lo, hi = got["theta_initial"], got["theta_min"], got["theta_max"]
            assert all(a <= t <= b for t, a, b in zip(th, lo, hi))
            assert 1.0 / (1.0 + r.mismatch) <= th[0] / base["theta_initial"][0] <= 1.0 / (1.0 - r.mismatch)
    else:
        payload = load_arm(sc.plant.machine).inertia.payload_mass
        assert r.arm_payload[0] <= payload <= r.arm_payload[1] and payload == round(payload)
        assert p.pump_flow_max is None or r.pump_flow[0] <= p.pump_flow_max <= r.pump_flow[1]
        base = ControllerConfig(kind=sc.controller.kind).params()["cylinders"]
        got = sc.controller.params()["cylinders"]
        for name in ("boom", "arm", "tilt"):
            for k in ("head_area", "rod_area"):
                assert abs(got[name][k] / base[name][k] - 1.0) <= r.mismatch * rel


def test_bad_arguments_raise_valueerror():
    with pytest.raises(ValueError, match="kind"):
        _draw(0, 0, kind="cylinder/lqr")
    with pytest.raises(ValueError):
        scenario_rng(-1, 0)
    with pytest.raises(ValueError):
        run_sweep(0)
    with pytest.raises(ValueError):
        run_sweep(1, workers=0)
    with pytest.raises(ConfigError, match="duration"):
        from_mapping(SweepRanges, {"duration": [3.0, 1.0]})
    with pytest.raises(ConfigError, match="mismatch"):
        from_mapping(SweepRanges, {"mismatch": 1.5})
    with pytest.raises(ConfigError, match="workspace_x"):
        from_mapping(SweepRanges, {"workspace_x": [0.1, float("nan")]})


def test_unreachable_workspace_raises_after_the_redraws():
    far = SweepRanges(workspace_x=(20.0, 21.0), max_redraws=3)
    with pytest.raises(ValueError, match="reachable"):
        _draw(0, 0, far, kind="arm/lightweight")


def test_arm_machine_file_sets_the_payload_only(tmp_path):
    p1 = arm_machine_file(75.0, directory=tmp_path)
    assert p1 == arm_machine_file(75.0, directory=tmp_path)   # content-addressed
    a, ref = load_arm(p1), load_arm(resolve_path("config/machine/wheel_loader_arm.yaml"))
    assert a.inertia.payload_mass == 75.0
    assert dataclasses.replace(a.inertia, payload_mass=ref.inertia.payload_mass) == ref.inertia
    assert a.geometry == ref.geometry
    with pytest.raises(ValueError):
        arm_machine_file(-1.0, directory=tmp_path)


# --------------------------------------------------------------------------- check_run can fail

@pytest.fixture(scope="module")
def cylinder_run():
    m = _draw(7, 1, FAST, kind="cylinder/arc")
    sc = scenario_of(m)
    return sc, run_scenario(sc)


def test_check_run_passes_a_clean_run_and_reports_the_pressure_bounds(cylinder_run):
    sc, rd = cylinder_run
    res = check_run(rd, sc)
    assert res["ok"] and all(res[k] == 0 for k in PROPERTY_KEYS)
    limits = load_yaml(resolve_path(sc.plant.machine))["plant"]["pressure_limits"]
    assert (res["cavitation_pressure"], res["relief_pressure"]) == pressure_bounds(sc) == \
        (limits["cavitation_pressure"], limits["relief_pressure"])
    assert res["pressure_min"] == min(rd.p_head.min(), rd.p_rod.min())
    e = rd.x[:, 0] - rd.planned_at(rd.t)[:, 0]
    assert res["rms_error"]["cylinder"] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-12)
    assert res["max_error_max"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)


@pytest.mark.parametrize("fault,key", [
    ("nan_x", "non_finite"), ("inf_command", "non_finite"), ("p_high", "pressure_high"),
    ("p_low", "pressure_low"), ("vp_over", "bound_violations"), ("ap_under", "bound_violations"),
    ("vmax_widened", "bounds_widened"), ("amin_widened", "bounds_widened")])
def test_check_run_detects_injected_faults(cylinder_run, fault, key):
    sc, rd0 = cylinder_run
    rd = copy.deepcopy(rd0)
    relief = pressure_bounds(sc)[1]
    k = rd.t_plan.size // 2
    if fault == "nan_x":
        rd.x[5, 0] = np.nan
    elif fault == "inf_command":
        rd.command[3, 0] = np.inf
    elif fault == "p_high":
        rd.p_rod[10, 0] = relief * (1.0 + 1e-9)
    elif fault == "p_low":
        rd.p_head[10, 0] = -1.0
    elif fault == "vp_over":
        rd.vp[k, 0] = rd.v_max[k, 0] * 1.001
    elif fault == "ap_under":
        rd.ap[k, 0] = rd.a_min[k, 0] * 1.001
    elif fault == "vmax_widened":
        rd.v_max = rd.v_max.copy()
        rd.v_max[k, 0] = sc.planner.v_max[0] * 1.001
    elif fault == "amin_widened":
        rd.a_min = rd.a_min.copy()
        rd.a_min[k, 0] = sc.planner.a_min[0] * 1.001
    res = check_run(rd, sc)
    assert res[key] >= 1 and not res["ok"]


def test_check_run_flags_a_planned_flow_above_the_pump_budget():
    m = _draw(7, 2, FAST, kind="arm/open_loop")
    m["planner"]["pump_flow_max"] = 7.5e-4
    sc = scenario_of(m)
    rd = run_scenario(sc)
    assert check_run(rd, sc)["flow_budget_violations"] == 0
    from ehm.sim import build

    head, rod = build.cylinder_areas(build.build_plant(sc.plant))
    k = rd.t_plan.size // 2
    rd.vp[k] = 0.0
    rd.vp[k, 0] = 1.01 * 7.5e-4 / head[0]          # boom alone extending above the budget
    assert check_run(rd, sc)["flow_budget_violations"] == 1
    rd.vp[k, 0] = -0.99 * 7.5e-4 / rod[0]          # retracting just inside it (rod-side area)
    assert check_run(rd, sc)["flow_budget_violations"] == 0


def test_check_run_rejects_mismatched_run_data(cylinder_run):
    _, rd = cylinder_run
    arm = scenario_of(_draw(7, 3, FAST, kind="arm/lightweight"))
    with pytest.raises(ValueError, match="cylinders"):
        check_run(rd, arm)


def test_summary_counts_failures_per_property():
    base = {k: 0 for k in PROPERTY_KEYS}
    rs = [dict(base, index=0, kind="cylinder/arc", ok=True, rms_error_max=1e-3, max_error_max=2e-3,
               pressure_min=1.0, pressure_max=2.0, relief_pressure=4.0),
          dict(base, index=1, kind="cylinder/arc", ok=False, bound_violations=7, rms_error_max=3e-3,
               max_error_max=4e-3, pressure_min=0.0, pressure_max=3.0, relief_pressure=4.0),
          dict(base, index=2, kind="arm/lightweight", ok=False, error=1)]
    assert failure_counts(rs) == dict(base, bound_violations=1, error=1)
    s = summarise(rs)
    assert s["failed"] == 2 and s["failed_indices"] == [1, 2]
    assert s["per_kind"]["cylinder/arc"]["rms_error"]["max"] == 3e-3
    assert s["per_kind"]["cylinder/arc"]["pressure_max_rel"]["median"] == pytest.approx(0.625)
    assert s["per_kind"]["arm/lightweight"] == {"n": 1, "failed": 1}


# --------------------------------------------------------------------------------- the sweeps

@pytest.fixture(scope="module")
def fast_sweep():
    return run_sweep(FAST_N, FAST_SEED, workers=2, ranges=FAST, chunksize=2)


def test_fast_sweep_runs_every_scenario_once_in_index_order(fast_sweep):
    assert [r["index"] for r in fast_sweep] == list(range(FAST_N))
    assert {r["kind"] for r in fast_sweep} == set(CASE_KINDS)
    assert failure_counts(fast_sweep)["error"] == 0, [r.get("exception") for r in fast_sweep if r["error"]]


@pytest.mark.parametrize("prop", ["non_finite", "pressure_low", "pressure_high", "bounds_widened",
                                  "flow_budget_violations", "bound_violations"])
def test_fast_sweep_property_holds_in_every_scenario(fast_sweep, prop):
    failing = [(FAST_SEED, r["index"], r["kind"], r[prop]) for r in fast_sweep if r[prop] != 0]
    assert failing == [], f"{prop} failed in (seed, index, kind, count) {failing}; reproduce with run_one"


def test_pool_results_equal_in_process_results(fast_sweep):
    drop = ("wall_time",)
    for i in (0, 1, 2):
        local = run_one(FAST_SEED, i, FAST)
        pooled = fast_sweep[i]
        assert {k: v for k, v in local.items() if k not in drop} == {k: v for k, v in pooled.items() if k not in drop}


@pytest.mark.slow
def test_sweep_1000_scenarios_hold_every_property():
    results = run_sweep(1000, 0, workers=2)
    counts = failure_counts(results)
    failing = [(r["index"], r["kind"]) for r in results if not r["ok"]]
    assert all(v == 0 for v in counts.values()), f"failures {counts} in (index, kind) {failing[:20]} (seed 0)"


# ------------------------------------------------------------------ paired comparison (issue 21, item 5)
def test_paired_scenarios_differ_only_in_the_controller():
    from ehm.sim.sweep import PAIRED_CONTROLLERS, paired_scenarios

    r = SweepRanges(paired=True)
    for index in range(6):
        maps = paired_scenarios(3, index, r)
        plant = next(iter(maps.values()))["sweep"]["kind"].split("/")[0]
        assert tuple(maps) == PAIRED_CONTROLLERS[plant]
        strip = [{k: v for k, v in m.items() if k not in ("controller", "sweep")} for m in maps.values()]
        assert all(s == strip[0] for s in strip[1:])
        kinds = [m["controller"]["kind"] for m in maps.values()]
        assert kinds == list(PAIRED_CONTROLLERS[plant])
        if plant == "cylinder":   # ARC and DRC share their nominal (mismatched) model
            assert maps["arc"]["controller"]["overrides"] == maps["drc"]["controller"]["overrides"]


def test_paired_run_reports_every_controller_side_by_side():
    from ehm.sim.sweep import run_one

    r = SweepRanges(paired=True, duration=(0.6, 0.8))
    results = [run_one(5, i, r) for i in range(2)]
    for res in results:
        assert res["kind"].endswith("/paired") and res["ok"], res
        assert len(res["paired_results"]) == 3
        assert all("rms_error_max" in s for s in res["paired_results"])
    s = summarise(results)
    assert s["n"] == 2 and s["failed"] == 0
    for plant, d in s["paired"].items():
        assert d["n"] >= 1 and len(d["controllers"]) == 3
        for share in d["lower_rms_share"].values():
            assert 0.0 <= share <= 1.0
