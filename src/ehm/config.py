"""Typed parameter loading: YAML mappings -> frozen dataclasses, with errors that name the key.

Every parameter set of ehm is a dataclass. ``from_mapping(cls, data)`` builds one from a plain mapping
(usually read from ``config/*.yaml``) and fails with :class:`ConfigError` naming the dotted key when a
key is missing, unknown, of the wrong type, or not finite. Nested dataclasses, ``tuple[float, ...]``,
``Optional[...]`` and ``Literal[...]`` fields are supported. Defaults declared on the dataclass are
used for missing keys that have one (the values in ``config/`` remain the reference set).

A dataclass may define ``validate(self)`` which raises ``ValueError`` for out-of-range values; the
loader calls it and re-raises as :class:`ConfigError` with the key path.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
from pathlib import Path
from typing import Any, Literal, Mapping, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

T = TypeVar("T")

#: Repository root (``src/ehm/config.py`` -> ``../../..``).
REPO_ROOT = Path(__file__).resolve().parents[2]
#: Directory holding machine descriptions and scenarios.
CONFIG_DIR = REPO_ROOT / "config"


class ConfigError(ValueError):
    """A configuration value is missing, unknown, mistyped or out of range. ``key`` is the dotted path."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"config key '{key}': {message}" if key else message)


def load_yaml(path: str | Path) -> dict:
    """Read a YAML file into a dict; raise ConfigError for a missing file or a non-mapping top level."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("", f"config file not found: {p}")
    with p.open() as fh:
        data = yaml.safe_load(fh)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError("", f"{p}: top level must be a mapping, got {type(data).__name__}")
    return data


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(key, f"expected a mapping for {tp.__name__}, got {type(value).__name__}")
        return from_mapping(tp, value, key)
    if origin is Union or origin is types.UnionType:
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(key, f"value {value!r} matches none of {args}: {'; '.join(errors)}")
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(key, f"must be one of {list(allowed)}, got {value!r}")
        return value
    if origin in (tuple, list):
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(key, f"expected a list, got {type(value).__name__}")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(key, f"expected {len(args)} entries, got {len(value)}")
            items = [_convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value))]
        else:
            elem = args[0] if args else Any
            items = [_convert(elem, v, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(key, f"expected a mapping, got {type(value).__name__}")
        kt, vt = get_args(tp) or (Any, Any)
        return {_convert(kt, k, f"{key}.{k}"): _convert(vt, v, f"{key}.{k}") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"expected a number, got {value!r}")
        f = float(value)
        if not math.isfinite(f):
            raise ConfigError(key, f"must be finite, got {value!r}")
        return f
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {value!r}")
        return value
    return value


def from_mapping(cls: type[T], data: Mapping[str, Any], prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; unknown or missing keys raise ConfigError naming them."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    if not isinstance(data, Mapping):
        raise ConfigError(prefix, f"expected a mapping, got {type(data).__name__}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"{where}{unknown[0]}", f"unknown key (allowed: {sorted(fields)})")
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(key, "missing required key")
            continue
        kwargs[name] = _convert(hints[name], data[name], key)
    try:
        obj = cls(**kwargs)
    except ValueError as exc:  # raised by __post_init__ validation
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(prefix, str(exc)) from exc
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ConfigError:
            raise
        except ValueError as exc:
            raise ConfigError(prefix, str(exc)) from exc
    return obj


def to_mapping(obj: Any) -> Any:
    """Inverse of :func:`from_mapping`: a dataclass (possibly nested) -> plain dict/list values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_mapping(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_mapping(v) for k, v in obj.items()}
    return obj


def load(cls: type[T], path: str | Path, section: str | None = None) -> T:
    """Load dataclass ``cls`` from YAML ``path`` (optionally from the top-level mapping ``section``)."""
    data = load_yaml(path)
    if section is not None:
        if section not in data:
            raise ConfigError(section, f"missing section in {path}")
        data = data[section]
    return from_mapping(cls, data, section or "")


def deep_merge(base: Mapping, patch: Mapping) -> dict:
    """``base`` with ``patch`` merged in recursively (mappings merge, everything else replaces)."""
    out = copy.deepcopy(dict(base))
    for k, v in patch.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def resolve_path(p: str | Path) -> Path:
    """A config path: absolute, or relative to the repository root (then to config/)."""
    p = Path(p)
    if p.is_absolute():
        return p
    for base in (REPO_ROOT, CONFIG_DIR):
        if (base / p).exists():
            return base / p
    return REPO_ROOT / p
