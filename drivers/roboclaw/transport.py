"""Byte transports for the RoboClaw driver: a pyserial port, or an in-process handler (lock-step).

A transport does one request/reply exchange at a time: `exchange(request, reply_len,
timeout_s)` writes the request and returns the bytes that arrived within `timeout_s` (possibly
fewer than `reply_len`, possibly none), or as soon as `complete(bytes so far)` says a reply of
variable length (Read Version) is whole; checking them is the caller's job. A port that vanished
(adapter unplugged, pty closed) raises `PortLost`; `reopen()` tries to get it back.
"""

from __future__ import annotations

import contextlib
import os
import select
import termios
import time
from collections.abc import Callable
from typing import Protocol

import serial

from drivers.roboclaw.protocol import wire_time_s

__all__ = ["InProcessTransport", "PortLost", "SerialTransport", "Transport"]


class PortLost(Exception):
    """The serial port is gone (unplugged adapter, closed pty, I/O error); reopen it."""


class Transport(Protocol):
    """One serial link, one exchange at a time."""

    @property
    def is_open(self) -> bool: ...

    def exchange(self, request: bytes, reply_len: int, timeout_s: float,
                 complete: Callable[[bytes], bool] | None = None) -> bytes:
        """Send `request`, return what arrived of a `reply_len`-byte reply within `timeout_s` [s]
        (or once `complete` is true of it)."""
        ...

    def reopen(self) -> bool:
        """Try to open the port again; True if it is open now."""
        ...

    def close(self) -> None: ...


class SerialTransport:
    """A pyserial port (8N1), read with select() against a deadline, never blocking longer.

    Before each request the input buffer is flushed: a reply that came too late for its own
    exchange must not be taken as the reply to the next one (its CRC, which covers the command
    it answers, would usually catch it, but not for a retry of the same command).
    """

    def __init__(self, path: str, baudrate: int, *, open_now: bool = True) -> None:
        """Open `path` at `baudrate` unless open_now is false; raises serial.SerialException/OSError."""
        self.path = path
        self.baudrate = baudrate
        self._serial: serial.Serial | None = None
        if open_now:
            try:
                self._serial = self._open()
            except termios.error as exc:  # pyserial lets termios' own error through
                raise OSError(f"{path}: {exc}") from exc

    def _open(self) -> serial.Serial:
        # timeout=0: pyserial's read returns what is there; the waiting is done by select() here.
        return serial.Serial(self.path, self.baudrate, timeout=0, write_timeout=0.1, exclusive=True)

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def exchange(self, request: bytes, reply_len: int, timeout_s: float,
                 complete: Callable[[bytes], bool] | None = None) -> bytes:
        port = self._serial
        if port is None:
            raise PortLost(f"{self.path}: not open")
        try:
            if port.in_waiting:
                port.reset_input_buffer()
            port.write(request)
            deadline = time.monotonic() + timeout_s
            buf = bytearray()
            fd = port.fileno()
            while len(buf) < reply_len and not (complete is not None and complete(bytes(buf))):
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                ready, _, _ = select.select([fd], [], [], remaining)
                if not ready:
                    break
                chunk = port.read(reply_len - len(buf))
                if not chunk:
                    # Readable but empty: the device went away (pyserial usually raises first).
                    raise PortLost(f"{self.path}: readable but no data (device disconnected?)")
                buf += chunk
            return bytes(buf)
        except (serial.SerialException, OSError, termios.error) as exc:  # tcflush raises termios.error
            self._drop()
            raise PortLost(f"{self.path}: {exc}") from exc

    def reopen(self) -> bool:
        self._drop()
        if not os.path.exists(self.path):
            return False
        try:
            self._serial = self._open()
        except (serial.SerialException, OSError, ValueError, termios.error):
            self._serial = None
            return False
        return True

    def close(self) -> None:
        self._drop()

    def _drop(self) -> None:
        port, self._serial = self._serial, None
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError, termios.error):  # already gone
                port.close()


class InProcessTransport:
    """Hands each request to `handler(request) -> reply` in this thread (lock-step simulation).

    Timing is modelled, not waited for: the reply arrives after the request and reply bytes'
    wire time at `baudrate` plus `extra_latency_s()`; a reply later than the timeout is lost
    (a real port would flush it before the next request). `available()` false means the port
    has vanished: exchanges raise PortLost and reopen fails until it is true again.
    """

    def __init__(
        self,
        handler: Callable[[bytes], bytes],
        baudrate: int,
        *,
        extra_latency_s: Callable[[], float] | None = None,
        available: Callable[[], bool] | None = None,
    ) -> None:
        self._handler = handler
        self.baudrate = baudrate
        self._extra_latency_s = extra_latency_s
        self._available = available
        self._open = True

    @property
    def is_open(self) -> bool:
        return self._open

    def exchange(self, request: bytes, reply_len: int, timeout_s: float,
                 complete: Callable[[bytes], bool] | None = None) -> bytes:
        if not self._open or (self._available is not None and not self._available()):
            self._open = False
            raise PortLost("in-process port: gone")
        reply = self._handler(request)[:reply_len]
        latency_s = wire_time_s(len(request) + len(reply), self.baudrate)
        if self._extra_latency_s is not None:
            latency_s += self._extra_latency_s()
        return reply if latency_s <= timeout_s else b""

    def reopen(self) -> bool:
        self._open = self._available is None or self._available()
        return self._open

    def close(self) -> None:
        self._open = False
