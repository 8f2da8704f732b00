"""The declared tick schedule (ehm.sim.schedule), its ROS-free executor (ehm.sim.ticking), the control
layer's safety behaviour (ehm.sim.layers.ControlLayer.step) and self-contained scenarios (issue 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehm.config import REPO_ROOT
from ehm.sim import build
from ehm.sim.layers import ControlLayer
from ehm.sim.loop import ClosedLoop
from ehm.sim.scenario import (deep_merge, expand_variants, load_scenario_mapping, resolve_scenario,
                              scenario_from_mapping, unresolved)
from ehm.sim.schedule import PORTS, layer_specs, reads_pressures
from ehm.sim.ticking import LayerTicker
from ehm.signals import CylinderMeasurement, PlannedSample

SCEN = REPO_ROOT / "config" / "scenarios"
ALL_RUNS = [(f.stem, name, m) for f in sorted(SCEN.glob("*.yaml"))
            for name, m in expand_variants(load_scenario_mapping(f)).items()]


CASE1 = next(m for s, _, m in ALL_RUNS if s == "case1_constrained")


# the lockstep schedule applies to every shipped run except those over a CAN bus (real time only)
LOCKSTEP_RUNS = [r for r in ALL_RUNS if (r[2].get("actuation") or {}).get("kind") != "can"]


def _runs(ids=False):
    return [f"{s}-{n}" for s, n, _ in LOCKSTEP_RUNS] if ids else [m for _, _, m in LOCKSTEP_RUNS]


def _counts(wait_for):
    return {w.rpartition(":")[0]: int(w.rpartition(":")[2]) for w in wait_for}


# --- the schedule ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mapping", _runs(), ids=_runs(True))
@pytest.mark.parametrize("record", [False, True])
def test_wait_for_counts_every_reader_of_every_published_topic(mapping, record):
    """Oracle: the readers of each topic counted by hand from the node descriptions (docs/design.md):
    cylinder_states ← controller (+recorder); planner_rate ← command + planner; batch ← the arm's command
    node; hydraulics ← a controller that reads pressures, a planner with bounds: machine (+recorder);
    setpoints ← planner (+rec.); planned ← controller (+rec.); valve_commands ← actuation (+rec.); the rest ←
    the recorder only."""
    sc = scenario_from_mapping(deep_merge(mapping, {"mode": "sim"}))
    r = int(record)
    h = int(sc.controller.kind in ("arc", "drc")
            or (sc.controller.kind == "lightweight" and sc.controller.params().get("pressure_damping", 0.0) > 0))
    h += int(sc.planner.bounds == "machine")   # the planner's machine-derived bounds read /ehm/hydraulics
    want = {"/ehm/cylinder_states": 1 + r, "/ehm/cylinder_states/planner_rate": 2,
            "/ehm/cylinder_states/batch": int(sc.plant.kind == "arm"), "/ehm/hydraulics": h + r,
            "/ehm/setpoints": 1 + r, "/ehm/planned": 1 + r, "/ehm/valve_commands": 1 + r}
    if record:
        want.update({"/ehm/controller_state": 1, "/clock": 1, "/ehm/end_effector/measured": 1,
                     "/ehm/end_effector/desired": 1})
    assert _counts(layer_specs(sc).wait_for(record)) == want


def test_wait_for_counts_the_readers_outside_the_schedule():
    """The description node reads the planner-rate states and the desired tool pose: each such reader adds
    one to its topic's count (an uncounted reader would fill the count of a layer not yet matched: the
    fresh-clone run in which the command node missed state 0 and the lockstep stalled 2 s)."""
    from ehm.nodes.topics import TOOL_READS

    sc = scenario_from_mapping(deep_merge(CASE1, {"mode": "sim"}))
    base = _counts(layer_specs(sc).wait_for(False))
    more = _counts(layer_specs(sc).wait_for(False, TOOL_READS["description"]))
    assert more["/ehm/cylinder_states/planner_rate"] == base["/ehm/cylinder_states/planner_rate"] + 1 == 3
    assert more["/ehm/end_effector/desired"] == base.get("/ehm/end_effector/desired", 0) + 1
    read = ("/ehm/cylinder_states/planner_rate", "/ehm/end_effector/desired")
    assert {k: v for k, v in more.items() if k not in read} == {k: v for k, v in base.items() if k not in read}
    with pytest.raises(ValueError, match="unknown port"):
        layer_specs(sc).wait_for(False, ["cylinder_state"])


def test_reads_pressures_from_the_controller_class_without_building_it():
    assert reads_pressures("arc") and reads_pressures("drc")
    assert not reads_pressures("open_loop") and not reads_pressures("pid")
    # the lightweight law reads them for its pressure feedback only (its parameters decide)
    assert reads_pressures("lightweight", {"pressure_damping": 0.3})
    assert not reads_pressures("lightweight", {"pressure_damping": 0.0})
    assert reads_pressures("some_future_kind")        # unknown: the safe assumption (wait for /ehm/hydraulics)


def test_layer_ticks_and_needs():
    s = layer_specs(scenario_from_mapping(CASE1))   # case1: 1 kHz / 100 Hz / 20 Hz
    assert (s.period_ns, s.planner_every, s.command_every) == (1_000_000, 10, 50)
    assert s.acting(0) == ["actuation", "command", "planner", "controller"]
    assert s.acting(10) == ["actuation", "planner", "controller"] and s.acting(3) == ["actuation", "controller"]
    assert s["planner"].needs(50) == ["state", "setpoint"] and s["planner"].needs(10) == ["state"]
    assert s["controller"].needs(10) == ["state", "hyd", "plan"] and s["controller"].needs(11) == ["state", "hyd"]
    assert s["controller"].may_die == {"plan"} and s["planner"].may_die == {"setpoint"}
    assert s["command"].may_die == frozenset()      # nothing to act on without the measured state
    assert all(p in PORTS for spec in s.layers.values() for p in list(spec.outputs) + spec.subscriptions(True))


# --- the ticker -----------------------------------------------------------------------------------------
class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _planner_ticker(clock, n=200, timeout=1.0, max_ticks=None):
    spec = layer_specs(scenario_from_mapping(CASE1))["planner"]
    acted, dead = [], []
    tk = LayerTicker(spec, n, timeout, lambda k, i: acted.append((k, dict(i))), lambda k, n_: dead.append((k, n_)),
                     clock=clock, max_ticks=max_ticks)
    return tk, acted, dead


def test_ticker_acts_in_order_once_the_inputs_of_a_tick_are_complete():
    clock = Clock()
    tk, acted, _ = _planner_ticker(clock)
    tk.put("state", 10, "s10")            # tick 10 before tick 0: filed, not acted on
    tk.put("state", 0, "s0")              # tick 0 (a command tick) still needs its setpoint
    assert acted == []
    tk.put("setpoint", 0, "sp0")
    assert acted == [(0, {"state": "s0", "setpoint": "sp0"}), (10, {"state": "s10"})]
    tk.put("state", 5, "x")               # not a planner tick: ignored
    tk.put("state", 0, "late")            # a past tick: ignored
    assert len(acted) == 2 and tk.k == 20


def test_ticker_declares_an_input_dead_after_the_timeout_and_waits_again_when_it_is_back():
    clock = Clock()
    tk, acted, dead = _planner_ticker(clock, n=300, timeout=1.0)
    tk.put("setpoint", 0, "sp0")
    tk.put("state", 0, "s0")
    for k in (10, 20, 30, 40):
        tk.put("state", k, k)
    tk.put("state", 50, "s50")            # command tick without its setpoint
    clock.t = 0.9
    tk.watch()
    assert tk.k == 50 and dead == []      # 0.9 s < timeout: still waiting
    clock.t = 1.1
    tk.watch()
    assert dead == [(50, "setpoint")] and acted[-1] == (50, {"state": "s50", "setpoint": None})
    for k in range(60, 110, 10):          # tick 100 does not wait for the dead input
        tk.put("state", k, k)
    assert acted[-1] == (100, {"state": 100, "setpoint": None})
    tk.put("setpoint", 150, "sp150")      # it is back ...
    for k in range(110, 210, 10):
        tk.put("state", k, k)
    assert (150, {"state": 150, "setpoint": "sp150"}) in acted
    assert acted[-1][0] == 190 and tk.k == 200    # ... so command tick 200 waits for its setpoint again


def test_ticker_never_declares_the_state_dead():
    clock = Clock()
    tk, acted, dead = _planner_ticker(clock, timeout=0.1)
    tk.put("setpoint", 0, "sp0")
    clock.t = 10.0
    tk.watch()
    assert acted == [] and dead == [] and not tk.overdue()


def test_ticker_with_max_ticks_goes_on_per_watch_call_once_an_input_is_dead():
    spec = layer_specs(scenario_from_mapping(CASE1))["actuation"]
    clock, acted = Clock(), []
    tk = LayerTicker(spec, 35, 1.0, lambda k, i: acted.append(k), clock=clock, max_ticks=10)
    tk.inputs.start_wait()
    clock.t = 2.0
    tk.watch()
    assert acted == list(range(10))
    tk.watch()
    tk.watch()
    tk.watch()
    assert acted == list(range(35)) and tk.finished


# --- the control layer's safety behaviour ------------------------------------------------------------------
def _control_layer(kind="arc"):
    m = deep_merge(CASE1, {"controller": {"kind": kind}})
    sc = scenario_from_mapping(m)
    plant = build.build_plant(sc.plant)
    return ControlLayer(build.build_controller(sc), sc.names), plant.measure()


def _sample(x=0.05):
    return PlannedSample([x], [0.0], [0.0], [-0.2], [0.2], [-1.0], [1.0])


def test_control_step_invalid_feedback_no_plan_and_stale_plan_are_neutral():
    layer, meas = _control_layer()
    s = layer.step(0.0, None, 1e-3, feedback_error="cylinder_states.position: non-finite value")
    assert s.neutral == "invalid feedback" and np.all(s.output.command == 0.0) and "non-finite" in s.detail
    assert not layer.initialised          # nothing to start from yet
    s = layer.step(0.0, meas, 1e-3, input_timeout=0.05)
    assert s.neutral == "no plan" and np.all(s.output.command == 0.0) and layer.initialised
    assert np.all(np.isnan(s.reference.position)) and np.all(np.isnan(s.output.position_error))
    layer.set_plan(0.0, _sample())
    assert layer.step(0.05, meas, 1e-3, input_timeout=0.05).neutral == ""        # age 0.05 s: not stale
    s = layer.step(0.051, meas, 1e-3, input_timeout=0.05)
    assert s.neutral == "plan stale" and "age 0.051 s" in s.detail and np.all(s.output.command == 0.0)
    assert s.output.mode == layer.controller.mode


def test_control_step_estop_is_neutral_with_the_controller_state_frozen():
    """While the e-stop is engaged the law is not evaluated: after the release the output equals that of a
    twin layer that never saw the e-stop ticks (θ̂ and integrators frozen)."""
    a, meas = _control_layer("pid")
    b, _ = _control_layer("pid")
    for layer in (a, b):
        layer.reset(meas)
        layer.set_plan(0.0, _sample(0.06))
    for k in range(5):
        s = a.step(k * 1e-3, meas, 1e-3, estop=True)
        assert s.neutral == "e-stop" and np.all(s.output.command == 0.0)
    ra = a.step(0.0, meas, 1e-3).output.command
    rb = b.step(0.0, meas, 1e-3).output.command
    assert np.array_equal(ra, rb) and np.any(ra != 0.0)


def test_control_step_without_faults_is_the_plain_tick():
    a, meas = _control_layer()
    b, _ = _control_layer()
    for layer in (a, b):
        layer.reset(meas)
        layer.set_plan(0.0, _sample(0.06))
    for k in range(20):
        ref, out = b.tick(k * 1e-3, meas, 1e-3)
        s = a.step(k * 1e-3, meas, 1e-3, input_timeout=0.05)
        assert s.neutral == "" and np.array_equal(s.output.command, out.command)


# --- self-contained scenarios ------------------------------------------------------------------------------
@pytest.mark.parametrize("mapping", _runs(), ids=_runs(True))
def test_resolved_scenario_builds_the_same_run_without_reading_any_file(mapping, monkeypatch):
    resolved = resolve_scenario(mapping)
    assert resolve_scenario(resolved) == resolved and unresolved(resolved) == mapping
    a = ClosedLoop(scenario_from_mapping(deep_merge(mapping, {"duration": 0.05}))).run()

    def no_files(*args, **kwargs):
        raise AssertionError(f"a file was read: {args}")

    import ehm.config
    import ehm.sim.scenario

    monkeypatch.setattr(ehm.config, "load_yaml", no_files)
    monkeypatch.setattr(ehm.sim.scenario, "load_yaml", no_files)
    monkeypatch.setattr(ehm.sim.scenario, "resolve_path", no_files)
    sc = scenario_from_mapping(deep_merge(resolved, {"duration": 0.05}))
    b = ClosedLoop(sc).run()
    assert np.array_equal(a.x, b.x) and np.array_equal(a.command, b.command)
    head, rod, stroke = build.geometry_arrays(build.cylinder_geometry(sc.plant))
    plant = build.build_plant(sc.plant)
    ph, pr = build.cylinder_areas(plant)
    assert np.array_equal(head, ph) and np.array_equal(rod, pr) and np.array_equal(stroke, build.strokes(plant))


def test_measurement_carries_the_tank_pressure_of_the_plant():
    for mapping in _runs():
        sc = scenario_from_mapping(mapping)
        meas: CylinderMeasurement = build.build_plant(sc.plant).measure()
        assert math.isfinite(meas.tank_pressure) and meas.tank_pressure >= 0.0
