"""One CAN bus shared by the drives on it: non-blocking receive, dispatch by id, counted errors.

`CanPort` implements `drivers.base.Port` on top of an injected python-can bus (`can.BusABC`):
socketcan, slcan, socketcand, virtual, ... are all chosen and built by the caller, never here.
Each drive registers a handler per arbitration id; `poll(now_s)` drains what has arrived and
hands each frame to its handler with the receive time `now_s` on the caller's clock.

Nothing here may raise into the 100 Hz loop: bad frames, handler bugs, receive and send
failures are all counted (see `counters()`) and dropped.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import can

__all__ = ["DEFAULT_MAX_FRAMES_PER_POLL", "BadFrame", "CanPort", "FrameHandler"]

_LOG = logging.getLogger(__name__)

# A 1 Mbit/s bus carries at most ~8 000 standard frames/s, i.e. ~80 per 10 ms cycle: 1000 per
# poll leaves ample room for bursts while a flood (a babbling node) cannot starve the loop.
DEFAULT_MAX_FRAMES_PER_POLL = 1000

FrameHandler = Callable[[can.Message, float], None]
"""Handler of one arbitration id: called with the message and its receive time now_s [s]."""


class BadFrame(ValueError):
    """A frame with a known id but a payload that cannot be used (wrong length, NaN, ...)."""


class CanPort:
    """A `drivers.base.Port` over one python-can bus; every method is non-blocking.

    Only standard (11-bit) data frames are dispatched. Remote frames, error frames, extended
    ids and ids nobody registered (other nodes' traffic) are counted in `ignored_frames`.
    """

    def __init__(
        self,
        bus: can.BusABC,
        frame_logger: can.Listener | None = None,
        max_frames_per_poll: int = DEFAULT_MAX_FRAMES_PER_POLL,
        log_clock: Callable[[], float] = time.time,
    ) -> None:
        """Wrap `bus` (owned from now on: `close()` shuts it down).

        frame_logger: any `can.Listener` (e.g. `can.Logger("run.asc")`), given every frame
            received and every frame sent successfully (sent ones with is_rx=False).
        max_frames_per_poll: upper bound of frames taken in by one `poll`.
        log_clock: stamps sent frames that carry no timestamp [s]; defaults to the epoch clock
            python-can stamps received frames with, so that both directions interleave in logs.
        """
        if max_frames_per_poll < 1:
            raise ValueError(f"max_frames_per_poll must be >= 1, got {max_frames_per_poll}")
        self._bus = bus
        self._logger = frame_logger
        self._max_frames = max_frames_per_poll
        self._log_clock = log_clock
        self._handlers: dict[int, FrameHandler] = {}
        self._cycle_hooks: list[Callable[[float], None]] = []
        self._unclaimed_observers: list[FrameHandler] = []
        self._closed = False
        # Plain int attributes (not a dict) keep the per-frame path cheap.
        self.rx_frames = 0
        self.tx_frames = 0
        self.ignored_frames = 0
        self.bad_frames = 0
        self.handler_errors = 0
        self.recv_errors = 0
        self.send_errors = 0
        self.poll_limit_hits = 0
        self.logger_errors = 0

    @property
    def bus(self) -> can.BusABC:
        """The wrapped python-can bus."""
        return self._bus

    def register(self, arbitration_id: int, handler: FrameHandler) -> None:
        """Route standard-id frames `arbitration_id` (0..0x7FF) to `handler(msg, now_s)`."""
        if not 0 <= arbitration_id <= 0x7FF:
            raise ValueError(f"arbitration id 0x{arbitration_id:X} is not an 11-bit id")
        if arbitration_id in self._handlers:
            raise ValueError(f"arbitration id 0x{arbitration_id:03X} is already registered")
        self._handlers[arbitration_id] = handler

    def unregister(self, arbitration_id: int) -> None:
        """Stop routing `arbitration_id`; its frames count as ignored from now on."""
        self._handlers.pop(arbitration_id, None)

    def poll(self, now_s: float) -> None:
        """Take in every pending frame (at most `max_frames_per_poll`) and dispatch it; never blocks.

        now_s: the caller's time [s], given to the handlers as the receive time.
        """
        if self._closed:
            return
        bus = self._bus
        handlers = self._handlers
        logger = self._logger
        for _ in range(self._max_frames):
            try:
                msg = bus.recv(timeout=0)
            except (can.CanError, OSError, ValueError) as exc:
                # A bus-off or unplugged adapter: count it, try again next cycle.
                self.recv_errors += 1
                _LOG.debug("CAN receive failed: %s", exc)
                return
            if msg is None:
                return
            self.rx_frames += 1
            if logger is not None:
                self._log(msg)
            if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                self.ignored_frames += 1
                continue
            handler = handlers.get(msg.arbitration_id)
            if handler is None:
                self.ignored_frames += 1
                if self._unclaimed_observers:
                    self._observe_unclaimed(msg, now_s)
                continue
            try:
                handler(msg, now_s)
            except BadFrame as exc:
                self.bad_frames += 1
                _LOG.debug("bad frame 0x%03X: %s", msg.arbitration_id, exc)
            except Exception:
                # A bug in a handler must not stop the loop; count it and log it once per hit.
                self.handler_errors += 1
                _LOG.exception("handler of 0x%03X failed", msg.arbitration_id)
        self.poll_limit_hits += 1

    def observe_unclaimed(self, observer: FrameHandler) -> None:
        """Also show observer(msg, now_s) every standard data frame no handler claims (still counted ignored).

        E.g. to notice another protocol's traffic on the bus. Exceptions are counted in
        handler_errors, never raised into the loop.
        """
        self._unclaimed_observers.append(observer)

    def _observe_unclaimed(self, msg: can.Message, now_s: float) -> None:
        for observer in self._unclaimed_observers:
            try:
                observer(msg, now_s)
            except Exception:
                self.handler_errors += 1
                _LOG.exception("observer of unclaimed frame 0x%03X failed", msg.arbitration_id)

    def add_cycle_hook(self, hook: Callable[[float], None]) -> None:
        """Run hook(now_s) at every end_cycle (e.g. a CANopen SYNC producer tied to the loop)."""
        self._cycle_hooks.append(hook)

    def end_cycle(self, now_s: float) -> None:
        """The loop's writes for this cycle are done: run the cycle hooks (never raises)."""
        for hook in self._cycle_hooks:
            try:
                hook(now_s)
            except Exception:
                self.handler_errors += 1
                _LOG.exception("CAN cycle hook failed")

    def send(self, msg: can.Message) -> bool:
        """Send `msg` without blocking; False (and `send_errors` + 1) if the bus refused it.

        The message is marked is_rx=False and, if it has no timestamp, stamped with the log
        clock, so that a frame logger records it as a transmitted frame.
        """
        if self._closed:
            self.send_errors += 1
            return False
        msg.is_rx = False
        if not msg.timestamp:
            msg.timestamp = self._log_clock()
        try:
            self._bus.send(msg, timeout=0)
        except (can.CanError, OSError, ValueError) as exc:
            # ValueError: some interfaces reject a message they cannot encode.
            self.send_errors += 1
            _LOG.debug("CAN send of 0x%03X failed: %s", msg.arbitration_id, exc)
            return False
        self.tx_frames += 1
        if self._logger is not None:
            self._log(msg)
        return True

    def counters(self) -> dict[str, int]:
        """Error and traffic counters since construction [frames or events]."""
        return {
            "rx_frames": self.rx_frames,
            "tx_frames": self.tx_frames,
            "ignored_frames": self.ignored_frames,
            "bad_frames": self.bad_frames,
            "handler_errors": self.handler_errors,
            "recv_errors": self.recv_errors,
            "send_errors": self.send_errors,
            "poll_limit_hits": self.poll_limit_hits,
            "logger_errors": self.logger_errors,
        }

    def close(self) -> None:
        """Stop the frame logger (flushing its file) and shut the bus down; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._logger is not None:
            try:
                self._logger.stop()
            except Exception:
                _LOG.exception("stopping the CAN frame logger failed")
        try:
            # Read what is still pending first: a TCP interface (socketcand) closed with unread
            # data resets the connection, and the peer may then drop the frames we sent last:
            # the zero and IDLE of the stop.
            for _ in range(self._max_frames):
                if self._bus.recv(timeout=0) is None:
                    break
        except (can.CanError, OSError, ValueError):
            pass  # nothing more to read: shut down all the same
        try:
            self._bus.shutdown()
        except (can.CanError, OSError) as exc:
            _LOG.warning("CAN bus shutdown failed: %s", exc)

    def _log(self, msg: can.Message) -> None:
        """Hand `msg` to the frame logger; a failing logger (disk full) never stops the loop."""
        assert self._logger is not None
        try:
            self._logger.on_message_received(msg)
        except Exception as exc:
            self.logger_errors += 1
            _LOG.debug("CAN frame logger failed: %s", exc)
