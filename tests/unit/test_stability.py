"""Hold-pose stability of the working arm (ehm.sim.stability, scripts/stability_map.py): the grid spans the
strokes, and at the pose where kp = 5 without damping terms limit-cycles (boom out, arm in: tool far out and
high) the lightweight controller with its filtered-velocity kv and pressure feedback holds still."""

import pytest

from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping
from ehm.sim.stability import hold_grid, run_hold

ARM = expand_variants(load_scenario_mapping("config/scenarios/arm_square.yaml"))["C1"]
FAR_HIGH = [0.4275, 0.02, 0.285]     # boom 95 % out, arm 5 %, tilt 95 %: tool at about (2.14, 2.35) m


def test_hold_grid_spans_every_stroke_with_margins():
    g = hold_grid([0.45, 0.40, 0.30], per_axis=5, margin=0.05)
    assert len(g) == 125 and len(set(g)) == 125
    for i, L in enumerate((0.45, 0.40, 0.30)):
        vals = sorted({p[i] for p in g})
        assert vals[0] == pytest.approx(0.05 * L) and vals[-1] == pytest.approx(0.95 * L) and len(vals) == 5
    with pytest.raises(ValueError):
        hold_grid([0.4], per_axis=1)


def test_lightweight_holds_where_the_undamped_law_limit_cycles():
    """Amplitude of x − x_r over [1.5, 2.5] s after a 10 mm move: the damped law < 0.1 mm on every cylinder,
    kp = 5 without kv and pressure feedback > 1 mm on the boom (a limit cycle, measured 3.3 mm)."""
    ok = run_hold(ARM, FAR_HIGH, duration=2.5, settle=1.5)
    assert ok.stable and ok.amplitude_max < 1e-4, ok
    bad = run_hold(deep_merge(ARM, {"controller": {"overrides": {"kp": 5.0, "kv": 0.0, "pressure_damping": 0.0}}}),
                   FAR_HIGH, duration=2.5, settle=1.5)
    assert not bad.stable and bad.amplitude[0] > 1e-3, bad
