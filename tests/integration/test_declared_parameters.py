"""Declared parameters (issue 16, item 2) through the parameter services, as a ROS user would use them:
the run's scenario.* / node.* parameters are read-only with descriptions (a set is refused with the reason,
not accepted and ignored), unknown names are refused, the live watchdog time has a described range, an
invalid value is refused with the reason and a valid one is in force at the next tick."""

from __future__ import annotations

from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, SetParameters

from ehm.nodes.common import make_executor, parameter_overrides
from ehm.sim.scenario import deep_merge, load_scenario_mapping
from ros_helpers import ros_context

pytestmark = pytest.mark.ros
SCEN = Path(__file__).resolve().parents[2] / "config" / "scenarios"
WAIT = 10.0     # [s wall] bound for a service answer


def _mapping() -> dict:
    m = load_scenario_mapping(SCEN / "case1_constrained.yaml")
    return deep_merge({k: v for k, v in m.items() if k != "variants"}, {"duration": 1.0})


def _call(ex, client, request):
    assert client.wait_for_service(timeout_sec=WAIT), f"no service {client.srv_name}"
    fut = client.call_async(request)
    ex.spin_until_future_complete(fut, timeout_sec=WAIT)
    assert fut.done(), f"{client.srv_name}: no answer"
    return fut.result()


def _string(name, value):
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))


def _double(name, value):
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))


def test_parameter_services_refuse_fixed_and_invalid_values_and_apply_live_ones():
    from ehm.nodes.controller import ControllerNode

    with ros_context() as ctx:
        node = ControllerNode(context=ctx, parameter_overrides=parameter_overrides({"scenario": _mapping(), "node": {"lockstep_timeout": 2.0}}))
        user = rclpy.create_node("param_user", context=ctx)
        ex = make_executor("single", context=ctx)
        ex.add_node(node)
        ex.add_node(user)
        try:
            setp = user.create_client(SetParameters, "/ehm/controller/set_parameters")
            desc = user.create_client(DescribeParameters, "/ehm/controller/describe_parameters")
            res = _call(ex, setp, SetParameters.Request(parameters=[
                _string("scenario.controller.kind", "nonsense"),
                _string("scenario.no_such_key", "x"),
                _double("watchdog.input_timeout", -1.0),
                _double("watchdog.input_timeout", float("nan"))]))
            ok = [r.successful for r in res.results]
            assert ok == [False, False, False, False], [r.reason for r in res.results]
            assert "read-only" in res.results[0].reason
            assert "unknown" in res.results[1].reason
            assert "watchdog.input_timeout" in res.results[2].reason and "range" in res.results[2].reason
            assert "watchdog.input_timeout" in res.results[3].reason
            assert node.get_parameter("scenario.controller.kind").value == "arc"
            assert node.options.input_timeout == 0.05

            res = _call(ex, setp, SetParameters.Request(parameters=[_double("watchdog.input_timeout", 0.2)]))
            assert res.results[0].successful, res.results[0].reason
            assert node.options.input_timeout == 0.2, "the valid live value is not in force"

            d = _call(ex, desc, DescribeParameters.Request(names=[
                "scenario.controller.kind", "node.lockstep_timeout", "watchdog.input_timeout"])).descriptors
            assert d[0].read_only and "scenario key 'controller.kind'" in d[0].description
            assert not d[2].read_only and "[s]" in d[2].description
            assert d[2].floating_point_range and d[2].floating_point_range[0].to_value == 10.0
        finally:
            ex.shutdown()
            user.destroy_node()
            node.destroy_node()
