"""CRC-8/SAE-J1850 frame checksum and rolling counter (ehm.hardware.e2e) against independent oracles."""

from __future__ import annotations

import pytest
from crccheck.crc import Crc8SaeJ1850
from hypothesis import given, strategies as st

from ehm.hardware import e2e
from ehm.hardware.e2e import CounterCheck, CounterResult, RollingCounter


def test_crc8_check_value():
    # the catalogued check value of CRC-8/SAE-J1850 (width 8, poly 0x1D, init 0xFF, xorout 0xFF)
    assert e2e.crc8(b"123456789") == 0x4B


@given(st.binary(max_size=64))
def test_crc8_equals_crccheck(data):
    assert e2e.crc8(data) == Crc8SaeJ1850.calc(data)


@given(st.integers(0, 0x7FF), st.binary(min_size=1, max_size=8))
def test_frame_crc_covers_id_and_payload(frame_id, payload):
    # the documented scheme: CRC over [id low byte, id high byte] + payload bytes 1..n-1
    expected = Crc8SaeJ1850.calc(bytes([frame_id & 0xFF, frame_id >> 8]) + payload[1:])
    assert e2e.frame_crc(frame_id, payload) == expected
    assert e2e.crc_ok(frame_id, e2e.protect(frame_id, payload))


def test_every_single_bit_error_and_a_foreign_id_are_detected():
    frame = e2e.protect(0x190, bytes([0, 0x03, 0xD9, 0xB6, 0x01, 0x00, 0x80]))
    for i in range(len(frame) * 8):
        bad = bytearray(frame)
        bad[i // 8] ^= 1 << (i % 8)
        assert not e2e.crc_ok(0x190, bad), f"bit {i} flip not detected"
    assert not e2e.crc_ok(0x191, frame)          # the same payload on another id
    assert not e2e.crc_ok(0x190, frame[:-1])     # truncated


def test_counter_classification():
    c = CounterCheck(max_lost=2)
    seq = [(5, CounterResult.INITIAL), (6, CounterResult.OK), (6, CounterResult.REPEATED), (7, CounterResult.OK),
           (10, CounterResult.LOST), (15, CounterResult.WRONG_SEQUENCE), (0, CounterResult.OK),
           (2, CounterResult.LOST), (2, CounterResult.REPEATED)]
    for value, want in seq:
        assert c.update(value) is want, value
    assert c.lost == 2 + 1       # 8, 9 and 1 missing
    assert c.rejected == 3
    c.reset()
    assert c.update(9) is CounterResult.INITIAL


def test_counter_wraps_modulo_16():
    c, s = CounterCheck(max_lost=0), RollingCounter(14)
    results = [c.update(s.next()) for _ in range(40)]
    assert results[0] is CounterResult.INITIAL and all(r is CounterResult.OK for r in results[1:])


@pytest.mark.parametrize("bad", [-1, 15, 1.5])
def test_counter_check_rejects_bad_max_lost(bad):
    with pytest.raises(ValueError, match="max_lost"):
        CounterCheck(bad)
