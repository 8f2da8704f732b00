"""A CAN bus between processes of one host, for tests and simulation without CAN hardware.

python-can's ``virtual`` interface connects only the buses of one process, and this machine has no
``vcan`` kernel module; the simulated ECU runs in its own process. :class:`LoopbackBus` is a python-can
``BusABC`` whose members exchange frames as UDP datagrams on 127.0.0.1 only: every bus of a channel binds
its own port and registers it as a file ``<directory>/<channel>/<port>`` (content: its pid); ``send``
delivers a copy of the frame to every other registered member (like a bus: broadcast, in order per
sender, nothing delivered to the sender unless ``receive_own_messages``). Received frames carry the
time they were put on the bus (the sender's ``time.time()`` at ``send``) as timestamp: on a CAN bus a
frame arrives within microseconds of its transmission, and SocketCAN stamps it in the kernel at its
arrival, not when the application reads it (a reader that drains its socket once per 1 ms period would
otherwise date every frame of the period at the drain). No arbitration, bit timing or bus errors are
modelled; error frames sent by a test are delivered like data frames.

Interface name for :func:`ehm.hardware.link.open_bus`: ``ehm_loopback``; ``channel`` is any name;
``directory`` defaults to ``$EHM_CAN_LOOPBACK_DIR`` or ``/tmp/ehm-can-loopback``.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import struct
import time
from pathlib import Path
from typing import Optional

import can

#: Wire format: timestamp [s] (double), arbitration id, flags, dlc, 64 data bytes.
_FMT = struct.Struct("<dIBB64s")
_F_EXT, _F_RTR, _F_ERR, _F_FD, _F_BRS, _F_ESI = 1, 2, 4, 8, 16, 32
#: Seconds between two scans of the channel directory for members that joined or left.
PEER_REFRESH = 0.05
#: Receive buffer requested per member [byte] (the kernel caps it at net.core.rmem_max).
RCVBUF = 4 * 1024 * 1024
_HOST = "127.0.0.1"


def default_directory() -> Path:
    return Path(os.environ.get("EHM_CAN_LOOPBACK_DIR", "/tmp/ehm-can-loopback"))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class LoopbackBus(can.BusABC):
    """See the module docstring."""

    def __init__(self, channel: str = "ehm", receive_own_messages: bool = False,
                 directory: Optional[str] = None, **kwargs):
        super().__init__(channel=channel, **kwargs)
        name = str(channel)
        if not name or "/" in name or name.startswith("."):
            raise can.CanInitializationError(f"bad loopback channel name {channel!r}")
        self.channel_info = f"ehm loopback channel {name}"
        self._dir = Path(directory) if directory else default_directory()
        self._chan_dir = self._dir / name
        self._chan_dir.mkdir(parents=True, exist_ok=True)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:   # as root the buffer may exceed net.core.rmem_max (SO_RCVBUFFORCE)
                self._sock.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), RCVBUF)
            except OSError:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
            self._sock.bind((_HOST, 0))
        except OSError as exc:
            self._sock.close()
            raise can.CanInitializationError(f"loopback bus: {exc}") from exc
        self._sock.setblocking(False)
        self.port = self._sock.getsockname()[1]
        self._own_file = self._chan_dir / str(self.port)
        self._own_file.write_text(str(os.getpid()))
        self.receive_own_messages = receive_own_messages
        self._peers: list[int] = []
        self._peers_at = -1.0
        self._open = True
        self.dropped = 0

    # ------------------------------------------------------------------ members
    def _refresh_peers(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._peers_at < PEER_REFRESH:
            return
        peers = []
        for entry in os.scandir(self._chan_dir):
            if not entry.name.isdigit():
                continue
            port = int(entry.name)
            if port == self.port:
                continue
            try:
                pid = int(Path(entry.path).read_text() or "0")
            except (OSError, ValueError):
                continue
            if pid and not _pid_alive(pid):
                try:   # a member that died without shutting down
                    os.unlink(entry.path)
                except OSError:
                    pass
                continue
            peers.append(port)
        self._peers = peers
        self._peers_at = now

    def _check_open(self) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")

    # ------------------------------------------------------------------ BusABC
    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        self._check_open()
        flags = ((_F_EXT if msg.is_extended_id else 0) | (_F_RTR if msg.is_remote_frame else 0)
                 | (_F_ERR if msg.is_error_frame else 0) | (_F_FD if msg.is_fd else 0)
                 | (_F_BRS if msg.bitrate_switch else 0) | (_F_ESI if msg.error_state_indicator else 0))
        data = bytes(msg.data)
        packet = _FMT.pack(time.time(), msg.arbitration_id, flags, len(data), data)
        self._refresh_peers()
        targets = list(self._peers)
        if self.receive_own_messages:
            targets.append(self.port)
        for port in targets:
            try:
                self._sock.sendto(packet, (_HOST, port))
            except BlockingIOError:
                self.dropped += 1
            except OSError as exc:
                if exc.errno in (errno.ECONNREFUSED, errno.ENOENT):
                    continue
                raise can.CanOperationError(f"loopback send failed: {exc}", exc.errno) from exc

    def _recv_internal(self, timeout: Optional[float]):
        self._check_open()
        try:
            packet = self._sock.recv(_FMT.size)
        except BlockingIOError:
            if timeout == 0:
                return None, False
            r, _, _ = select.select([self._sock], [], [], timeout)
            if not r:
                return None, False
            try:
                packet = self._sock.recv(_FMT.size)
            except BlockingIOError:
                return None, False
        except OSError as exc:
            if exc.errno == errno.ECONNREFUSED:   # ICMP of a member that left: not an error of ours
                return None, False
            raise can.CanOperationError(f"loopback receive failed: {exc}", exc.errno) from exc
        if len(packet) != _FMT.size:
            return None, False
        sent, arb, flags, dlc, data = _FMT.unpack(packet)
        msg = can.Message(timestamp=sent, arbitration_id=arb, is_extended_id=bool(flags & _F_EXT),
                          is_remote_frame=bool(flags & _F_RTR), is_error_frame=bool(flags & _F_ERR),
                          is_fd=bool(flags & _F_FD), bitrate_switch=bool(flags & _F_BRS),
                          error_state_indicator=bool(flags & _F_ESI), dlc=dlc, data=data[:dlc],
                          channel=self.channel_info, is_rx=True, check=False)
        return msg, False

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        if self._open:
            self._open = False
            try:
                os.unlink(self._own_file)
            except OSError:
                pass
            self._sock.close()
        super().shutdown()
