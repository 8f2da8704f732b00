"""The bridge's connection to the bus: opening, receiving, sending, bus state and reconnection.

:class:`CanLink` never raises on a bus failure: a python-can ``CanError`` from ``send``/``recv``, a
closed bus, SocketCAN error frames and (where an interface implements it) ``BusABC.state`` become bus
events ``(kind, detail)`` with kind one of ``open``, ``closed``, ``active``, ``passive``, ``bus_off``, which
the safety logic turns into states. A failed bus is shut down and reopened every
``timeouts.reconnect`` seconds.

SocketCAN reports the controller state in error frames (linux/can/error.h): class bit CAN_ERR_BUSOFF
(0x40) = bus-off, CAN_ERR_RESTARTED (0x100) = the controller restarted (after ``restart-ms``), and
CAN_ERR_CRTL (0x04) with data[1] flags RX/TX_WARNING (0x04/0x08), RX/TX_PASSIVE (0x10/0x20) and
ACTIVE (0x40, back to error-active). A bus-off SocketCAN controller only recovers if the interface was
configured with ``restart-ms`` (or restarted by hand); reopening the socket does not restart it.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import can

from ehm.hardware.config import BusParams

CAN_ERR_CRTL = 0x004
CAN_ERR_BUSOFF = 0x040
CAN_ERR_RESTARTED = 0x100
CAN_ERR_CRTL_WARNING = 0x04 | 0x08
CAN_ERR_CRTL_PASSIVE = 0x10 | 0x20
CAN_ERR_CRTL_ACTIVE = 0x40
#: Most frames :meth:`CanLink.receive` takes in one call (bounds the time of one bridge update).
MAX_FRAMES_PER_RECEIVE = 1000
#: Interval between two reads of ``BusABC.state`` on interfaces that implement it [s].
STATE_POLL = 0.01


def open_bus(params: BusParams) -> can.BusABC:
    """A python-can bus for ``params`` (``ehm_loopback``: :class:`ehm.hardware.loopback.LoopbackBus`;
    any other name goes to ``can.Bus`` without reading python-can config files)."""
    if params.interface == "ehm_loopback":
        from ehm.hardware.loopback import LoopbackBus

        return LoopbackBus(params.channel, receive_own_messages=params.receive_own_messages)
    kwargs = {"receive_own_messages": params.receive_own_messages}
    if params.interface == "virtual":
        kwargs["preserve_timestamps"] = True
    else:
        kwargs["bitrate"] = params.bitrate
    return can.Bus(interface=params.interface, channel=params.channel, ignore_config=True, **kwargs)


def error_frame_event(msg: can.Message) -> Optional[tuple[str, str]]:
    """The bus event an error frame reports, or None (protocol errors only)."""
    cls = msg.arbitration_id
    data = bytes(msg.data)
    if cls & CAN_ERR_BUSOFF:
        return "bus_off", "error frame: bus-off"
    if cls & CAN_ERR_CRTL and len(data) > 1:
        if data[1] & CAN_ERR_CRTL_PASSIVE:
            return "passive", "error frame: controller error-passive"
        if data[1] & CAN_ERR_CRTL_ACTIVE:
            return "active", "error frame: controller back to error-active"
    if cls & CAN_ERR_RESTARTED:
        return "active", "error frame: controller restarted"
    return None


def _implements_state(bus: can.BusABC) -> bool:
    return type(bus).state is not can.BusABC.state


class CanLink:
    """See the module docstring.

    Parameters
    ----------
    params : BusParams
    reconnect_interval : float
        Seconds between reopening attempts of a failed bus.
    factory : callable, optional
        ``factory(params) -> BusABC`` (default :func:`open_bus`); tests inject buses through it.
    """

    def __init__(self, params: BusParams, reconnect_interval: float, factory: Callable = open_bus):
        self.params = params
        self.reconnect_interval = reconnect_interval
        self.factory = factory
        self.bus: Optional[can.BusABC] = None
        self.events: list[tuple[str, str]] = []
        self.reconnects = 0
        self.failures = 0
        self.tx_errors = 0
        self.last_error = ""
        self._next_attempt = -math.inf
        self._state_poll_at = -math.inf
        self._opened_once = False
        self.controller = "closed"
        self.listeners: list = []

    @property
    def is_open(self) -> bool:
        return self.bus is not None

    def _event(self, kind: str, detail: str) -> None:
        self.events.append((kind, detail))
        if kind in ("active", "passive", "bus_off"):
            self.controller = kind

    def take_events(self) -> list[tuple[str, str]]:
        ev, self.events = self.events, []
        return ev

    def ensure_open(self, now: float) -> bool:
        """Open the bus if it is closed and an attempt is due; True if it is open."""
        if self.bus is not None:
            return True
        if now < self._next_attempt:
            return False
        self._next_attempt = now + self.reconnect_interval
        try:
            self.bus = self.factory(self.params)
        except (can.CanError, OSError, ValueError, NotImplementedError) as exc:
            self.last_error = f"open {self.params.interface}:{self.params.channel} failed: {exc}"
            return False
        if self._opened_once:
            self.reconnects += 1
        self._opened_once = True
        self.controller = "active"
        self._event("open", f"{self.params.interface}:{self.params.channel}")
        return True

    def fail(self, detail: str, now: float) -> None:
        """Declare the bus failed: shut it down; the next attempt to reopen after reconnect_interval."""
        self.failures += 1
        self.last_error = detail
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except Exception:  # a broken bus may fail to shut down as well; it is dropped either way
                pass
        self.bus = None
        self.controller = "closed"
        self._next_attempt = now + self.reconnect_interval
        self._event("closed", detail)

    def receive(self, now: float) -> list[can.Message]:
        """All frames waiting (non-blocking); error frames become events and are not returned."""
        if self.bus is None:
            return []
        out = []
        try:
            for _ in range(MAX_FRAMES_PER_RECEIVE):
                msg = self.bus.recv(timeout=0.0)
                if msg is None:
                    break
                for lst in self.listeners:
                    lst.on_message_received(msg)
                if msg.is_error_frame:
                    ev = error_frame_event(msg)
                    if ev is not None:
                        self._event(*ev)
                    continue
                out.append(msg)
        except can.CanError as exc:
            self.fail(f"receive failed: {exc}", now)
            return out
        self._poll_state(now)
        return out

    def _poll_state(self, now: float) -> None:
        if self.bus is None or now < self._state_poll_at or not _implements_state(self.bus):
            return
        self._state_poll_at = now + STATE_POLL
        try:
            st = self.bus.state
        except (can.CanError, NotImplementedError):
            return
        kind = {can.BusState.ACTIVE: "active", can.BusState.PASSIVE: "passive",
                can.BusState.ERROR: "bus_off"}.get(st)
        if kind and kind != self.controller:
            self._event(kind, f"bus state {st.name}")

    def send(self, msg: can.Message, now: float) -> bool:
        """Send one frame; a CanError fails the bus (False)."""
        if self.bus is None:
            return False
        try:
            self.bus.send(msg, timeout=0.0)
        except can.CanError as exc:
            self.tx_errors += 1
            self.fail(f"send failed: {exc}", now)
            return False
        for lst in self.listeners:
            lst.on_message_received(msg)
        return True

    def close(self) -> None:
        if self.bus is not None:
            try:
                self.bus.shutdown()
            finally:
                self.bus = None
                self.controller = "closed"
