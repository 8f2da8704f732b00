"""Issue 21 item 4's arm-square targets, measured on the full 14 s scenario (offline loop, lockstep; the graph
gives the same bits, tests/integration/test_graph.py): the lightweight controller C1 keeps RMS(x − x_p) ≤ 0.5 mm
on every cylinder and its final |x − x_p| is at least 10× below the open-loop C3's, with payloads of 0 and
150 kg (the shipped case carries 50 kg). Measured (README): 150 kg C1 RMS 0.215 / 0.379 / 0.314 mm,
C3/C1 final 49 / 142 / 79 ×; 0 kg C1 RMS 0.127 / 0.297 / 0.302 mm, C3/C1 final 91 / 115 / 81 ×."""

import pytest

from ehm.analysis.metrics import cylinder_metrics
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping
from ehm.sim.sweep import arm_machine_file

RUNS = expand_variants(load_scenario_mapping("config/scenarios/arm_square.yaml"))


def _metrics(variant: str, payload: float) -> dict:
    m = RUNS[variant]
    m = deep_merge(m, {"plant": {"machine": arm_machine_file(payload, m["plant"]["machine"])}})
    return cylinder_metrics(run_scenario(scenario_from_mapping(m)))


@pytest.mark.parametrize("payload", [0.0, 150.0])
def test_lightweight_square_rms_and_final_error_against_open_loop(payload):
    c1, c3 = _metrics("C1", payload), _metrics("C3", payload)
    for name in ("boom", "arm", "tilt"):
        assert c1[name]["rms_x_minus_xp"] <= 0.5e-3, (name, c1[name])
        assert c3[name]["final_abs_x_minus_xp"] >= 10.0 * c1[name]["final_abs_x_minus_xp"], (name, c1[name], c3[name])
