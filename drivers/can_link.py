"""The link side of a `CanPort`: naming I/O failures, reading error frames, rebuilding the bus.

What python-can raises when a link fails (docs/drives.md §7): a
`can.CanError` (ENOBUFS "No buffer space available [Error Code 105]", "Transmit buffer full",
ENETDOWN, ENODEV, ENXIO), a raw `OSError` (socketcand's BrokenPipeError after a dropped TCP
connection, `SocketcanBus()` with the adapter gone: errno 19), `termios.error` (slcan over a
vanished tty; not an OSError) or a `ValueError`. `LINK_ERRORS` is that tuple; `describe_error`
names one such error with its errno.

Error frames (`msg.is_error_frame`, class bits in the arbitration id: linux/can/error.h)
report the controller's state: `read_error_frame` turns one into an `ErrorFrameEvent`.

`Backoff` spaces rebuild attempts (0.2 s doubling to 2 s); `Rebuild` runs one attempt of the
bus factory, inline or on a short-lived helper thread that hands the new bus over, so that a
factory that blocks (a TCP connect) never blocks the control loop.
"""

from __future__ import annotations

import contextlib
import errno
import termios
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final, Literal

import can

__all__ = [
    "BACKOFF_FIRST_S",
    "BACKOFF_MAX_S",
    "LINK_ERRORS",
    "Backoff",
    "BusFactory",
    "ErrorFrameEvent",
    "Rebuild",
    "describe_error",
    "read_error_frame",
]

LINK_ERRORS: Final = (can.CanError, OSError, termios.error, ValueError)
"""Everything a python-can bus raises when its link fails (SerialException is an OSError)."""

BusFactory = Callable[[], can.BusABC]
"""Builds a fresh bus on the same link; raises one of LINK_ERRORS (or any Exception) when it cannot."""

BACKOFF_FIRST_S: Final = 0.2  # the first rebuild attempt this long after the loss [s]
BACKOFF_MAX_S: Final = 2.0  # attempts at most this far apart [s]

# linux/can/error.h: error classes (in the arbitration id) and controller states (data[1]).
CAN_ERR_CRTL: Final = 0x004
CAN_ERR_BUSOFF: Final = 0x040
CAN_ERR_RESTARTED: Final = 0x100
CAN_ERR_CRTL_TX_WARNING: Final = 0x08
CAN_ERR_CRTL_TX_PASSIVE: Final = 0x20
CAN_ERR_CRTL_ACTIVE: Final = 0x40


def _error_code(exc: BaseException) -> int | None:
    code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
    if code is None and isinstance(exc, termios.error) and exc.args and isinstance(exc.args[0], int):
        code = exc.args[0]
    if code is None and isinstance(exc.__cause__, OSError):  # wrapped (slcan): the cause holds it
        code = exc.__cause__.errno
    return code if isinstance(code, int) else None


def describe_error(where: str, exc: BaseException) -> str:
    """`where: Type: message (ERRNO)`, e.g. "send: CanOperationError: Failed to transmit: No
    buffer space available [Error Code 105] (ENOBUFS)"."""
    text = f"{where}: {type(exc).__name__}: {exc}"
    name = errno.errorcode.get(_error_code(exc) or -1)
    if name is not None and name not in text:
        text += f" ({name})"
    if "Transmit buffer full" in text and "ENOBUFS" not in text:
        text += " (transmit queue full)"
    return text


@dataclass(frozen=True, slots=True)
class ErrorFrameEvent:
    """What one error frame says about the link.

    kind: "bus-off", "error-passive" (the transmit error counter reached 128: a stalled
    transmitter, e.g. drives without power), "restarted" (the controller restarted after a
    bus-off), "active" (back to error-active), "warning" or "other"; `fails_link` for the
    first two: the link cannot be trusted to carry setpoints.
    """

    kind: Literal["bus-off", "error-passive", "restarted", "active", "warning", "other"]
    text: str

    @property
    def fails_link(self) -> bool:
        return self.kind in ("bus-off", "error-passive")


def read_error_frame(msg: can.Message) -> ErrorFrameEvent:
    """Decode an error frame (python-can passes the error class in the arbitration id)."""
    classes = msg.arbitration_id & 0x1FFFFFFF
    ctrl = msg.data[1] if len(msg.data) > 1 else 0
    if classes & CAN_ERR_BUSOFF:
        return ErrorFrameEvent("bus-off", "bus-off (error frame CAN_ERR_BUSOFF)")
    if classes & CAN_ERR_CRTL and ctrl & CAN_ERR_CRTL_TX_PASSIVE:
        return ErrorFrameEvent("error-passive", "error-passive, transmitter stalled (error frame CAN_ERR_CRTL "
                                                "TX_PASSIVE: no node acknowledges, e.g. drives without power)")
    if classes & CAN_ERR_RESTARTED:
        return ErrorFrameEvent("restarted", "controller restarted after bus-off (error frame CAN_ERR_RESTARTED)")
    if classes & CAN_ERR_CRTL and ctrl & CAN_ERR_CRTL_ACTIVE:
        return ErrorFrameEvent("active", "back to error-active (error frame CAN_ERR_CRTL ACTIVE)")
    if classes & CAN_ERR_CRTL and ctrl & CAN_ERR_CRTL_TX_WARNING:
        return ErrorFrameEvent("warning", "error warning (error frame CAN_ERR_CRTL TX_WARNING)")
    return ErrorFrameEvent("other", f"error frame class 0x{classes:03X}")


class Backoff:
    """Delays between rebuild attempts [s]: `first_s`, doubling, at most `max_s`; `reset()` after success."""

    __slots__ = ("first_s", "max_s", "next_s")

    def __init__(self, first_s: float = BACKOFF_FIRST_S, max_s: float = BACKOFF_MAX_S) -> None:
        if not 0.0 < first_s <= max_s:
            raise ValueError(f"backoff: need 0 < first_s <= max_s, got {first_s!r}, {max_s!r}")
        self.first_s = first_s
        self.max_s = max_s
        self.next_s = first_s

    def take(self) -> float:
        """The delay before the next attempt [s]; the one after it doubles."""
        delay_s = self.next_s
        self.next_s = min(self.max_s, self.next_s * 2.0)
        return delay_s

    def reset(self) -> None:
        self.next_s = self.first_s


class Rebuild:
    """One attempt of the bus factory: inline (lock-step) or on a helper thread (real time).

    `result()` is None while the attempt runs, then (bus, None) or (None, error) once.
    The helper thread never touches the port: it only hands over what the factory returned.
    """

    def __init__(self, factory: BusFactory, *, threaded: bool, name: str = "can-rebuild") -> None:
        self._factory = factory
        self._done = threading.Event()
        self._bus: can.BusABC | None = None
        self._error: BaseException | None = None
        self._abandoned = False
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._run, name=name, daemon=True)
            self._thread.start()
        else:
            self._run()

    def _run(self) -> None:
        bus: can.BusABC | None = None
        error: BaseException | None = None
        try:
            bus = self._factory()
        except Exception as exc:  # whatever the factory raises is the attempt's failure, named later
            error = exc
        with self._lock:
            abandoned = self._abandoned
            self._bus, self._error = (None, error) if abandoned else (bus, error)
            self._done.set()
        if abandoned and bus is not None:
            _shutdown_quietly(bus)  # the port was closed meanwhile: nobody will use this bus

    def result(self) -> tuple[can.BusABC | None, BaseException | None] | None:
        """None while running; then (bus, None) or (None, error)."""
        if not self._done.is_set():
            return None
        return self._bus, self._error

    def abandon(self, join_s: float = 0.5) -> None:
        """The port closes or gives up on it: a bus the attempt still returns is shut down, not handed over."""
        with self._lock:
            self._abandoned = True
            bus, self._bus = self._bus, None
        if bus is not None:
            _shutdown_quietly(bus)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(join_s)


def _shutdown_quietly(bus: can.BusABC) -> None:
    with contextlib.suppress(Exception):  # a dead bus may fail to shut down; it is dropped either way
        bus.shutdown()
