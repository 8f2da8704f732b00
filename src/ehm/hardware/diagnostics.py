"""Plain diagnostic records of the hardware layer (no ROS import).

One :class:`Diagnostic` mirrors one ``diagnostic_msgs/DiagnosticStatus``: a level with the same byte
values (OK 0, WARN 1, ERROR 2, STALE 3), a name (``can_bridge/<part>``), a one-line message, a hardware
id and key/value strings. A node maps them 1:1 onto a ``DiagnosticArray``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class Level(enum.IntEnum):
    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class Diagnostic:
    level: Level
    name: str
    message: str
    hardware_id: str = ""
    values: dict[str, str] = field(default_factory=dict)

    def __str__(self) -> str:
        vals = ", ".join(f"{k}={v}" for k, v in self.values.items())
        return f"[{self.level.name}] {self.name}: {self.message}" + (f" ({vals})" if vals else "")


def worst(diagnostics) -> Level:
    """The highest level among ``diagnostics`` (OK for none)."""
    return max((d.level for d in diagnostics), default=Level.OK)
