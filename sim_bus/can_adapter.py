"""A simulated CAN adapter with the field faults of docs/drives.md §7-§8, for the daemon's end.

`FaultyAdapter(channel).open(channel)` returns a `FaultyBus`: a python-can bus on the in-process
`virtual` channel that raises exactly what python-can raises for each field fault, and delivers
the error frames the kernel would. Use `open` as the bus factory (`VirtualCanLink.open_bus`), so
that the reconnect path itself is exercised: while the adapter is unplugged, opening raises
`OSError(ENODEV)` as `can.Bus(interface="socketcan")` does.

Faults, switched at run time (each applies to the buses opened through this adapter):
- `enobufs(sends)`: the next `sends` sends raise ENOBUFS ("No buffer space available [Error
  Code 105]"), the frames are lost; `tx_full(sends)`: "Transmit buffer full" (error_code None).
- `netdown()` / `netup()`: the interface goes down: one receive raises ENETDOWN, then receive
  returns nothing; every send raises ENETDOWN; after `netup` the same bus works again.
- `unplug()` / `replug()`: the adapter vanishes: one receive raises ENODEV, every send ENXIO;
  such a bus never recovers, and opening a new one raises OSError(ENODEV) until `replug`.
- `broken_pipe()`: a socketcand connection reset: receive returns nothing, sends raise
  BrokenPipeError (not a CanError), for that bus; new buses work.
- `error_frame(kind)`: every open bus receives an error frame: "bus-off" (CAN_ERR_BUSOFF),
  "restarted" (CAN_ERR_RESTARTED), "error-passive" (CAN_ERR_CRTL, TX_PASSIVE, TEC 128).
`opens` records every open attempt (the `clock()` time and whether it succeeded).
"""

from __future__ import annotations

import errno
import threading
from collections import deque
from collections.abc import Callable
from typing import Any, Literal

import can

from sim_bus.virtual_fast import open_virtual

__all__ = ["ErrorFrameKind", "FaultyAdapter", "FaultyBus", "error_frame"]

ErrorFrameKind = Literal["bus-off", "restarted", "error-passive"]

# linux/can/error.h
_CAN_ERR_CRTL, _CAN_ERR_BUSOFF, _CAN_ERR_RESTARTED, _CAN_ERR_CNT = 0x004, 0x040, 0x100, 0x200
_CAN_ERR_CRTL_TX_PASSIVE = 0x20


def error_frame(kind: ErrorFrameKind) -> can.Message:
    """The error frame python-can's SocketCAN interface delivers for `kind` (class bits in the id, dlc 8)."""
    data = bytearray(8)
    if kind == "bus-off":
        can_id = _CAN_ERR_BUSOFF
    elif kind == "restarted":
        can_id = _CAN_ERR_RESTARTED
    else:
        can_id = _CAN_ERR_CRTL | _CAN_ERR_CNT
        data[1] = _CAN_ERR_CRTL_TX_PASSIVE
        data[6] = 128  # TEC
    return can.Message(arbitration_id=can_id, data=data, is_error_frame=True, is_extended_id=False)


class FaultyAdapter:
    """The faults of one simulated adapter, shared by every bus opened through it."""

    def __init__(self, channel: str, clock: Callable[[], float] = lambda: 0.0) -> None:
        self.channel = channel
        self.clock = clock
        self.unplugged = False
        self.down = False
        self.opens: list[tuple[float, bool]] = []  # (clock time, opened) of every open attempt
        self._enobufs = 0
        self._tx_full = 0
        self._buses: list[FaultyBus] = []
        self._lock = threading.Lock()

    # --- the bus factory ---------------------------------------------------------------------
    def open(self, channel: str | None = None) -> FaultyBus:
        """A bus on the adapter's channel; OSError(ENODEV) while unplugged (as SocketcanBus())."""
        with self._lock:
            if self.unplugged:
                self.opens.append((self.clock(), False))
                raise OSError(errno.ENODEV, "No such device")
            self.opens.append((self.clock(), True))
            bus = FaultyBus(self, channel or self.channel)
            self._buses = [b for b in self._buses if not b.closed] + [bus]
            return bus

    # --- switches ------------------------------------------------------------------------------
    def enobufs(self, sends: int = 1) -> None:
        self._enobufs = sends

    def tx_full(self, sends: int = 1) -> None:
        self._tx_full = sends

    def netdown(self) -> None:
        self.down = True
        for bus in self._live():
            bus.pending_recv_error = can.CanOperationError("Error receiving: Network is down", errno.ENETDOWN)

    def netup(self) -> None:
        self.down = False

    def unplug(self) -> None:
        self.unplugged = True
        for bus in self._live():
            bus.dead = True
            bus.pending_recv_error = can.CanOperationError("Error receiving: No such device", errno.ENODEV)

    def replug(self) -> None:
        self.unplugged = False

    def broken_pipe(self) -> None:
        for bus in self._live():
            bus.pipe_broken = True

    def error_frame(self, kind: ErrorFrameKind) -> None:
        for bus in self._live():
            bus.injected.append(error_frame(kind))

    def _live(self) -> list[FaultyBus]:
        with self._lock:
            return [b for b in self._buses if not b.closed]

    # --- used by the buses -----------------------------------------------------------------------
    def take_send_fault(self) -> can.CanOperationError | None:
        if self._enobufs > 0:
            self._enobufs -= 1
            return can.CanOperationError("Failed to transmit: No buffer space available", errno.ENOBUFS)
        if self._tx_full > 0:
            self._tx_full -= 1
            return can.CanOperationError("Transmit buffer full")
        return None


class FaultyBus(can.BusABC):
    """A python-can `virtual` bus behind a `FaultyAdapter`."""

    def __init__(self, adapter: FaultyAdapter, channel: str, **kwargs: Any) -> None:
        self._adapter = adapter
        self._inner = open_virtual(channel)
        self.channel_info = f"faulty adapter on virtual {channel}"
        self.injected: deque[can.Message] = deque()
        self.pending_recv_error: can.CanOperationError | None = None
        self.dead = False  # unplugged while open: never recovers
        self.pipe_broken = False
        self.closed = False
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.closed:
            raise can.CanOperationError("Cannot operate on a closed bus")
        if self.pipe_broken:
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")
        if self.dead:
            raise can.CanOperationError("Failed to transmit: No such device or address", errno.ENXIO)
        if self._adapter.down:
            raise can.CanOperationError("Failed to transmit: Network is down", errno.ENETDOWN)
        fault = self._adapter.take_send_fault()
        if fault is not None:
            raise fault
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.closed:
            raise can.CanOperationError("Cannot operate on a closed bus")
        error, self.pending_recv_error = self.pending_recv_error, None
        if error is not None:
            raise error
        if self.injected:
            return self.injected.popleft(), False
        if self.dead or self.pipe_broken or self._adapter.down:
            self._drain()  # what arrives meanwhile is lost, as on a dead socket
            return None, False
        return self._inner.recv(0), False

    def _drain(self) -> None:
        while self._inner.recv(0) is not None:
            pass

    def shutdown(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._inner.shutdown()
        super().shutdown()
