"""End-to-end protection of CAN frames: CRC-8 checksum and rolling counter (no ROS import).

Layout rule of every cyclic frame in the shipped DBC files: byte 0 is the ``Crc`` signal, bits 8..11 the
``Counter`` signal (``ehm.hardware.codec`` checks this when it loads a DBC).

Checksum: CRC-8/SAE-J1850 — polynomial x⁸ + x⁴ + x³ + x² + 1 (0x1D), initial value 0xFF, no reflection,
final XOR 0xFF (check value 0x4B over the ASCII bytes ``123456789``). It is computed over the data id,
the 11-bit (or 29-bit) frame id as two little-endian bytes (low byte, high byte of the id's low 16 bits),
followed by the payload bytes 1 .. DLC−1, i.e. everything but the CRC byte. This is the scheme of AUTOSAR
E2E profile 1 with both data-id bytes: a frame copied onto another id, a bit error anywhere in the
payload or a wrong length fails the check.

Counter: 4 bits, incremented by the sender once per transmission of that frame, modulo 16.
:class:`CounterCheck` classifies each received value against the previous one: a step of 1 is ``OK``, a
step of 2 .. ``1 + max_lost`` is ``LOST`` (frames missing, tolerated), a step of 0 is ``REPEATED`` (a
frozen sender or a replayed frame) and any other step is ``WRONG_SEQUENCE``; the first frame and the first
after :meth:`CounterCheck.reset` (e.g. after a timeout) are ``INITIAL``.
"""

from __future__ import annotations

import enum

#: CRC-8/SAE-J1850 parameters.
CRC8_POLY = 0x1D
CRC8_INIT = 0xFF
CRC8_XOR_OUT = 0xFF
#: Counter modulus (4-bit counter).
COUNTER_MODULUS = 16


def _table(poly: int) -> tuple[int, ...]:
    out = []
    for byte in range(256):
        c = byte
        for _ in range(8):
            c = ((c << 1) ^ poly) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        out.append(c)
    return tuple(out)


_TABLE = _table(CRC8_POLY)


def crc8(data: bytes | bytearray, init: int = CRC8_INIT) -> int:
    """CRC-8/SAE-J1850 of ``data`` (init 0xFF, final XOR 0xFF)."""
    c = init
    t = _TABLE
    for b in data:
        c = t[c ^ b]
    return c ^ CRC8_XOR_OUT


def frame_crc(frame_id: int, data: bytes | bytearray) -> int:
    """The checksum of a frame: CRC-8 over the two data-id bytes and ``data[1:]`` (byte 0 is the CRC)."""
    c = CRC8_INIT
    t = _TABLE
    c = t[c ^ (frame_id & 0xFF)]
    c = t[c ^ ((frame_id >> 8) & 0xFF)]
    for b in data[1:]:
        c = t[c ^ b]
    return c ^ CRC8_XOR_OUT


def protect(frame_id: int, data: bytes | bytearray) -> bytes:
    """``data`` with byte 0 set to its checksum (the counter must already be encoded)."""
    buf = bytearray(data)
    if not buf:
        raise ValueError("a protected frame needs at least the CRC byte")
    buf[0] = frame_crc(frame_id, buf)
    return bytes(buf)


def crc_ok(frame_id: int, data: bytes | bytearray) -> bool:
    """Whether byte 0 of ``data`` is the frame's checksum."""
    return len(data) >= 1 and data[0] == frame_crc(frame_id, data)


class CounterResult(enum.Enum):
    INITIAL = "initial"
    OK = "ok"
    LOST = "lost"
    REPEATED = "repeated"
    WRONG_SEQUENCE = "wrong sequence"

    @property
    def acceptable(self) -> bool:
        """Whether a frame with this result may be used."""
        return self in (CounterResult.INITIAL, CounterResult.OK, CounterResult.LOST)


class CounterCheck:
    """Receiver-side check of one frame's rolling counter (see the module docstring).

    Parameters
    ----------
    max_lost : int
        Most consecutive frames that may be missing between two accepted frames (0 .. 14).
    """

    def __init__(self, max_lost: int = 1):
        if not (isinstance(max_lost, int) and 0 <= max_lost <= COUNTER_MODULUS - 2):
            raise ValueError(f"max_lost must be an integer in [0, {COUNTER_MODULUS - 2}], got {max_lost!r}")
        self.max_lost = max_lost
        self.last: int | None = None
        self.lost = 0          # frames reported missing so far
        self.rejected = 0      # frames rejected (repeated or out of sequence)

    def reset(self) -> None:
        """Forget the previous counter (the next frame is INITIAL)."""
        self.last = None

    def update(self, counter: int) -> CounterResult:
        """Classify ``counter`` and remember it if the frame is acceptable."""
        counter = int(counter) % COUNTER_MODULUS
        if self.last is None:
            self.last = counter
            return CounterResult.INITIAL
        step = (counter - self.last) % COUNTER_MODULUS
        if step == 1:
            result = CounterResult.OK
        elif step == 0:
            result = CounterResult.REPEATED
        elif step <= 1 + self.max_lost:
            result = CounterResult.LOST
            self.lost += step - 1
        else:
            result = CounterResult.WRONG_SEQUENCE
        if result.acceptable:
            self.last = counter
        else:
            self.rejected += 1
            # resynchronise on the received value: a sender that restarted its counter is then accepted
            # from its next frame on, while this frame stays rejected
            self.last = counter
        return result


class RollingCounter:
    """Sender side: the counter value of the next transmission."""

    def __init__(self, start: int = 0):
        self.value = int(start) % COUNTER_MODULUS

    def next(self) -> int:
        v = self.value
        self.value = (v + 1) % COUNTER_MODULUS
        return v
