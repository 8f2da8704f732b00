"""Reading a CDR-serialised message without deserialising it (no ROS import): the header stamp."""

from __future__ import annotations

import struct

from ehm.sim.layers import NS_PER_S  # one definition of the tick clock


def stamp_ns(data: bytes) -> int | None:
    """The leading builtin_interfaces/Time of a CDR payload (a Header's stamp, Clock.clock), in ns; None
    if the payload is too short."""
    if len(data) < 12:
        return None
    little = data[1] & 0x01
    sec, nsec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    return sec * NS_PER_S + nsec
