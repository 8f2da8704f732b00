"""ehm.config: typed loading with errors that name the key."""

from dataclasses import dataclass, field
from typing import Literal, Optional

import pytest

from ehm.config import ConfigError, from_mapping, load, to_mapping


@dataclass(frozen=True)
class Inner:
    gain: float
    names: tuple[str, ...] = ()

    def validate(self):
        if self.gain <= 0:
            raise ValueError(f"gain must be > 0, got {self.gain}")


@dataclass(frozen=True)
class Outer:
    inner: Inner
    kind: Literal["a", "b"] = "a"
    limit: Optional[float] = None
    table: dict[str, Inner] = field(default_factory=dict)


def test_builds_nested_and_defaults():
    o = from_mapping(Outer, {"inner": {"gain": 2, "names": ["x"]}, "table": {"k": {"gain": 1.5}}})
    assert o.inner.gain == 2.0 and isinstance(o.inner.gain, float) and o.inner.names == ("x",)
    assert o.kind == "a" and o.limit is None and o.table["k"].gain == 1.5
    assert from_mapping(Outer, to_mapping(o)) == o


@pytest.mark.parametrize("data, key", [
    ({}, "inner"),                                               # missing
    ({"inner": {"gain": 1.0, "gian": 2}}, "inner.gian"),         # unknown
    ({"inner": {"gain": "fast"}}, "inner.gain"),                 # mistyped
    ({"inner": {"gain": float("nan")}}, "inner.gain"),           # not finite
    ({"inner": {"gain": -1.0}}, "inner"),                        # validate()
    ({"inner": {"gain": 1.0}, "kind": "c"}, "kind"),             # not in Literal
    ({"inner": {"gain": 1.0}, "table": {"k": {"gain": 0}}}, "table.k"),
    ({"inner": {"gain": True}}, "inner.gain"),                   # bool is not a number
])
def test_errors_name_the_key(data, key):
    with pytest.raises(ConfigError) as exc:
        from_mapping(Outer, data)
    assert exc.value.key == key
    assert key in str(exc.value)


def test_missing_file_and_section(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load(Inner, tmp_path / "nope.yaml")
    f = tmp_path / "x.yaml"
    f.write_text("other: {gain: 1}\n")
    with pytest.raises(ConfigError, match="missing section"):
        load(Inner, f, section="inner")
    assert load(Inner, f, section="other").gain == 1.0
