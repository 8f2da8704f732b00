"""Nested configuration <-> flat ROS 2 parameters (no ROS import).

ROS parameters are flat names with primitive or homogeneous-array values. A node's configuration is a
nested mapping (what the scenario YAML holds). :func:`flatten` turns it into ``ros__parameters``:
mappings become dotted names, homogeneous lists of numbers/strings/bools become array parameters, and
anything else (lists of mappings, lists of lists, empty lists, None) becomes a string holding JSON with
the prefix ``json:``. :func:`unflatten` is the exact inverse, so ``unflatten(flatten(x)) == x`` (ints in a
float array are widened to float).
"""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

JSON_PREFIX = "json:"


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _homogeneous_array(v: list) -> list | None:
    if not v:
        return None
    if all(isinstance(x, bool) for x in v):
        return list(v)
    if all(_is_number(x) for x in v):
        if all(isinstance(x, int) for x in v):
            return list(v)
        if not all(math.isfinite(float(x)) for x in v):
            return None
        return [float(x) for x in v]
    if all(isinstance(x, str) for x in v):
        return list(v)
    return None


def flatten(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten a nested mapping into ROS parameter names/values (see module docstring)."""
    out: dict[str, Any] = {}
    for key, value in config.items():
        if not isinstance(key, str) or not key or "." in key:
            raise ValueError(f"parameter key {key!r} under '{prefix}' must be a non-empty string without '.'")
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, Mapping):
            if not value:
                out[name] = JSON_PREFIX + "{}"
            else:
                out.update(flatten(value, name))
        elif isinstance(value, (list, tuple)):
            arr = _homogeneous_array(list(value))
            out[name] = arr if arr is not None else JSON_PREFIX + json.dumps(list(value))
        elif value is None:
            out[name] = JSON_PREFIX + "null"
        elif isinstance(value, str) and value.startswith(JSON_PREFIX):
            out[name] = JSON_PREFIX + json.dumps(value)
        elif isinstance(value, float) and not math.isfinite(value):
            out[name] = JSON_PREFIX + json.dumps(value)
        else:
            out[name] = value
    return out


def _decode(value: Any) -> Any:
    if isinstance(value, str) and value.startswith(JSON_PREFIX):
        return json.loads(value[len(JSON_PREFIX):])
    if isinstance(value, tuple):
        return list(value)
    if hasattr(value, "tolist"):  # array.array / numpy from rclpy
        return value.tolist()
    return value


def unflatten(params: Mapping[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten`: dotted names -> nested dicts, ``json:`` strings decoded."""
    out: dict[str, Any] = {}
    for name in sorted(params):
        parts = name.split(".")
        d = out
        for p in parts[:-1]:
            nxt = d.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ValueError(f"parameter '{name}' conflicts with scalar parameter '{p}'")
            d = nxt
        d[parts[-1]] = _decode(params[name])
    return out


def params_file(node_name: str, config: Mapping[str, Any]) -> dict:
    """The ``--params-file`` document for one node: ``{node_name: {ros__parameters: {...}}}``."""
    return {node_name: {"ros__parameters": flatten(config)}}
