"""The planner node with the machine-derived bounds (issue 15): lockstep graph = offline loop bit for bit
(the planner is fed the same hydraulic state in both), the bounds in force published on /ehm/planned,
and the live limit parameters in real time (validated, applied, never loosening the machine's bounds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ehm.analysis.bagdata import load_run
from ehm.nodes.inprocess import run_inprocess
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, scenario_from_mapping

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def _run(name: str, variant: str, duration: float, patch=None):
    data = deep_merge(load_scenario_mapping(SCEN / f"{name}.yaml"), {"duration": duration})
    m = expand_variants(data)[variant]
    return deep_merge(m, patch or {})


@pytest.mark.parametrize("variant", ["C1_pump36", "C1_jerk"])
def test_machine_bounds_graph_equals_offline_loop(tmp_path, variant):
    mapping = _run("arm_square_8s", variant, 1.6)      # the first side starts at t = 1 s
    assert run_inprocess(mapping, tmp_path / "bag", timeout=240)
    rd = load_run(tmp_path / "bag")
    off = run_scenario(scenario_from_mapping(mapping))
    for field in ("x", "v", "p_head", "p_rod", "xp", "vp", "ap", "v_min", "v_max", "a_min", "a_max"):
        assert np.array_equal(getattr(rd, field), getattr(off, field)), f"{field} not bit-identical"
    # the bounds published are the machine's (the sections' asymmetric velocity bounds, below the caps)
    from ehm.sim.build import machine_model
    vmin, vmax = machine_model(scenario_from_mapping(mapping)).velocity_bounds()
    assert np.all(rd.v_max <= vmax) and np.all(rd.v_min >= vmin)
    if variant == "C1_jerk":   # the third order shares the pump statically: λ = Q / Σ max(A_h v_max, A_r |v_min|)
        m = machine_model(scenario_from_mapping(mapping))
        lam = m.pump_flow_max / sum(max(ah * vh, ar * -vl) for ah, ar, vh, vl in
                                    zip(m.head_area, m.rod_area, vmax, vmin))
        assert np.allclose(rd.v_max, lam * vmax, rtol=1e-12) and lam < 1.0
    else:
        assert np.any(rd.v_max == vmax) and np.any(rd.v_min == vmin)


@pytest.mark.timing
def test_live_limits_in_real_time():
    """Real-time mode: the planner recomputes its bounds from the live /ehm/hydraulics and publishes them;
    the live limit parameters are validated (bad values refused with a reason, the limit in force kept),
    applied from the next planner tick (checked after 0.3 s = 30 planner periods of margin), and can
    never loosen the machine's own bounds."""
    import time

    import rclpy
    from ehm_msgs.msg import CylinderTrajectory
    from rclpy.parameter import Parameter

    from ehm.nodes.common import TOPICS, make_executor, qos
    from ehm.nodes.inprocess import build_graph, graph_executor
    from ehm.sim.build import machine_model

    mapping = _run("arm_square_8s", "C1", 600.0, {"mode": "realtime"})
    vmin, vmax = machine_model(scenario_from_mapping(mapping)).velocity_bounds()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        nodes = build_graph(mapping, None, context=ctx)
        drv = rclpy.create_node("limits_driver", context=ctx)
        planned = []
        drv.create_subscription(CylinderTrajectory, TOPICS["planned"],
                                # (stamp [s]: the planner's clock when it computed the sample, bounds, velocity)
                                lambda m: planned.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                                                          np.array(m.velocity_min),
                                                          np.array(m.velocity_max), np.array(m.velocity))), qos())
        ex = make_executor(graph_executor(nodes), context=ctx)   # real time in one process: events
        for n in [*nodes.values(), drv]:
            ex.add_node(n)

        def spin_for(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)   # the real-time actuation node's period timer steps its periods

        def since(t0):   # samples computed more than 0.3 s after t0 (by their stamps: a backlog in this
            # test's deep subscription would deliver older ones late)
            return [p for p in planned if p[0] > t0 + 0.3]

        planner = nodes["planner"]
        spin_for(2.0)
        assert planned, "no planned samples"
        assert planner.layer.planner._obs is not None, "the planner never observed the hydraulic state"
        lo = np.array([p[1] for p in planned])
        hi = np.array([p[2] for p in planned])
        assert np.all(hi <= vmax) and np.all(lo >= vmin) and np.any(hi == vmax)   # the machine's bounds

        for bad in ([Parameter("limits.speed_scale", value=1.5)], [Parameter("limits.speed_scale", value=0.0)],
                    [Parameter("limits.speed_cap", value=[0.1, 0.1])],
                    [Parameter("limits.speed_cap", value=[0.1, -0.1, 0.1])]):
            res = planner.set_parameters(bad)
            assert not res[0].successful and "rejected" in res[0].reason
        assert planner.layer.planner.operator_limit.speed_scale == 1.0

        t0 = time.time()   # the ROS system clock of the stamps
        assert planner.set_parameters([Parameter("limits.speed_scale", value=0.5)])[0].successful
        spin_for(1.5)
        late = since(t0)
        assert late
        for _, lo, hi, v in late:
            assert np.all(hi <= 0.5 * vmax + 1e-12) and np.all(lo >= 0.5 * vmin - 1e-12)
        # caps above the machine's bounds and scale 1: the machine's bounds again, never wider
        t1 = time.time()
        assert planner.set_parameters([Parameter("limits.speed_scale", value=1.0),
                                       Parameter("limits.speed_cap", value=[1.0, 1.0, 1.0])])[0].successful
        spin_for(1.0)
        for _, lo, hi, v in since(t1):
            assert np.all(hi <= vmax) and np.all(lo >= vmin)
        ex.shutdown()
        for n in [*nodes.values(), drv]:
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
