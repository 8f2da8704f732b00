"""Node parameters: the nested configuration a node gets (scenario + its options) <-> ROS parameters."""

from __future__ import annotations

from typing import Any, Mapping

from rclpy.node import Node

from ehm.config import ConfigError, from_mapping
from ehm.rosparams import flatten, unflatten


def node_config(node: Node) -> dict:
    """All parameters of ``node`` (declared from the params file overrides) as a nested mapping."""
    params = {name: p.value for name, p in node.get_parameters_by_prefix("").items()
              if name not in ("use_sim_time", "start_type_description_service")}
    return unflatten(params)


def load_config(node: Node, cls, key: str | None = None):
    """Typed configuration of a node; a ConfigError is logged (naming the key) and re-raised."""
    data = node_config(node)
    if key is not None:
        data = data.get(key, {})
    try:
        return from_mapping(cls, data, key or "")
    except ConfigError as exc:
        node.get_logger().fatal(f"invalid parameters: {exc}")
        raise


def node_kwargs(**kwargs) -> dict[str, Any]:
    """Constructor keywords shared by all ehm nodes (parameters come from --params-file overrides, or
    from ``parameter_overrides`` when a test builds the node in-process); extra keywords (context, ...)
    are passed through to rclpy's Node. The node's namespace is :data:`ehm.nodes.topics.DEFAULT_NAMESPACE`
    (``/ehm``) unless given (``namespace=``) or remapped (``--ros-args -r __ns:=/m1``, which wins)."""
    from ehm.nodes.topics import DEFAULT_NAMESPACE

    return {"automatically_declare_parameters_from_overrides": True,
            "allow_undeclared_parameters": True, "namespace": DEFAULT_NAMESPACE, **kwargs}


def parameter_overrides(config: Mapping[str, Any]) -> list:
    """rclpy Parameters for a nested node configuration (what --params-file would give)."""
    from rclpy.parameter import Parameter

    return [Parameter(name, value=value) for name, value in flatten(config).items()]
