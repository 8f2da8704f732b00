"""The loopback bus between processes (ehm.hardware.loopback) as a python-can bus."""

from __future__ import annotations

import subprocess
import sys
import time

import can
import pytest

from ehm.hardware.loopback import LoopbackBus
from conftest import unique_channel


def test_frames_reach_every_other_member_in_order(tmp_path):
    ch = unique_channel("lb")
    a, b, c = (LoopbackBus(ch, directory=str(tmp_path)) for _ in range(3))
    try:
        for i in range(200):
            a.send(can.Message(arbitration_id=0x190, data=bytes([i, 1, 2]), is_extended_id=False))
        a.send(can.Message(arbitration_id=0x40, is_error_frame=True, data=bytes(8), is_extended_id=False))
        for bus in (b, c):
            got = [bus.recv(timeout=1.0) for _ in range(201)]
            assert [m.data[0] for m in got[:200]] == list(range(200))
            assert all(m.arbitration_id == 0x190 and m.dlc == 3 and not m.is_error_frame for m in got[:200])
            assert got[200].is_error_frame and got[200].arbitration_id == 0x40
        assert a.recv(timeout=0.05) is None               # not to the sender itself
    finally:
        for bus in (a, b, c):
            bus.shutdown()
    assert not any((tmp_path / ch).iterdir())            # members unregister


def test_between_processes_and_a_dead_member_is_dropped(tmp_path):
    ch = unique_channel("lbp")
    me = LoopbackBus(ch, directory=str(tmp_path))
    code = ("import can, sys; from ehm.hardware.loopback import LoopbackBus;"
            f"b = LoopbackBus({ch!r}, directory={str(tmp_path)!r});"
            "m = b.recv(timeout=10); b.send(can.Message(arbitration_id=m.arbitration_id + 1, data=m.data,"
            " is_extended_id=False)); import os; os._exit(0)")          # exits without unregistering
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        for _ in range(200):                              # until the child has registered
            if len(list((tmp_path / ch).iterdir())) == 2:
                break
            time.sleep(0.05)
        me._refresh_peers(force=True)
        me.send(can.Message(arbitration_id=0x100, data=b"\x01\x02", is_extended_id=False))
        reply = me.recv(timeout=10)
        assert reply is not None and reply.arbitration_id == 0x101 and reply.data == b"\x01\x02"
        proc.wait(timeout=10)
        me._refresh_peers(force=True)
        assert me._peers == [] and len(list((tmp_path / ch).iterdir())) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
        me.shutdown()


def test_closed_bus_raises_can_operation_error(tmp_path):
    bus = LoopbackBus(unique_channel("lbc"), directory=str(tmp_path))
    bus.shutdown()
    with pytest.raises(can.CanOperationError):
        bus.send(can.Message(arbitration_id=1, data=b"", is_extended_id=False))
    with pytest.raises(can.CanOperationError):
        bus.recv(timeout=0)
