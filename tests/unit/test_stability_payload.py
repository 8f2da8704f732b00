"""The lightweight controller's worst hold pose of the 150 kg stability map (scripts/stability_map.py
--payload 150, README: 125 of 125 poses stable, largest amplitude 0.057 mm at boom and arm in, tilt out) holds
with the shipped gains: oscillation amplitude of x − x_r below 0.1 mm over the hold's fourth second on every
cylinder (margin: 0.057 mm measured, deterministic lockstep run)."""

from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping
from ehm.sim.stability import run_hold
from ehm.sim.sweep import arm_machine_file

ARM = expand_variants(load_scenario_mapping("config/scenarios/arm_square.yaml"))["C1"]
WORST_150KG = [0.0225, 0.02, 0.285]     # boom 5 %, arm 5 %, tilt 95 % of stroke: tool at about (1.19, −0.89) m


def test_worst_pose_of_the_150kg_map_holds():
    m = deep_merge(ARM, {"plant": {"machine": arm_machine_file(150.0, ARM["plant"]["machine"])}})
    r = run_hold(m, WORST_150KG)
    assert r.stable and r.amplitude_max < 1e-4, r
    # the same pose without the damping terms (kp = 5, no kv, no pressure feedback) limit-cycles (measured 2.0 mm)
    bad = run_hold(deep_merge(m, {"controller": {"overrides": {"kp": 5.0, "kv": 0.0, "pressure_damping": 0.0}}}),
                   WORST_150KG)
    assert not bad.stable and bad.amplitude_max > 1e-3, bad
