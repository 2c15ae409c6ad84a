"""One CAN bus shared by the drives on it: non-blocking receive, dispatch by id, counted errors.

`CanPort` implements `drivers.base.Port` on top of an injected python-can bus (`can.BusABC`):
socketcan, slcan, socketcand, virtual, ... are all chosen and built by the caller, never here.
Each drive registers a handler per arbitration id; `poll(now_s)` drains what has arrived and
hands each frame to its handler with the receive time `now_s` on the caller's clock.

Nothing here may raise into the 100 Hz loop: bad frames, handler bugs, receive and send
failures are all counted (see `counters()`) and dropped.

The link (`link_status()`): a receive or send error (`drivers.can_link.LINK_ERRORS`), a
bus-off or error-passive error frame, or (with `silence_timeout_s`) no frame at all for that
long makes the link "lost" at once: the bus is shut down (nothing queued in it goes out
later) and every send is dropped until it is back. It is rebuilt by the injected
`bus_factory` with backoff (0.2 s doubling to 2 s; `drivers.can_link`), on a helper thread
in real time so that a blocking connect never holds up the loop; without a factory the same
bus is tried again. The link is "reconnecting" while attempts fail and until the rebuilt bus
carries its first frame (or, with a silence timeout, has stayed quiet without failing for that
long: drives that talk only once configured, such as rebooted CiA 402 drives, must not keep it
down), then "connected". The port never re-arms anything: what to do about a lost link is the
caller's.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import can

from drivers.base import LINK_CONNECTED, LINK_LOST, LINK_RECONNECTING, LinkState, LinkStatus
from drivers.can_link import LINK_ERRORS, Backoff, BusFactory, Rebuild, describe_error, read_error_frame

__all__ = ["DEFAULT_MAX_FRAMES_PER_POLL", "BadFrame", "CanPort", "FrameHandler"]

_LOG = logging.getLogger(__name__)

# A rebuild attempt still running after this long (a gateway that accepted the connection but
# never answers the handshake) is given up and a new one started [s].
REBUILD_ATTEMPT_LIMIT_S = 10.0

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
        *,
        bus_factory: BusFactory | None = None,
        threaded_rebuild: bool = True,
        silence_timeout_s: float | None = None,
        name: str | None = None,
    ) -> None:
        """Wrap `bus` (owned from now on: `close()` shuts it down).

        frame_logger: any `can.Listener` (e.g. `can.Logger("run.asc")`), given every frame
            received and every frame sent successfully (sent ones with is_rx=False).
        max_frames_per_poll: upper bound of frames taken in by one `poll`.
        log_clock: stamps sent frames that carry no timestamp [s]; defaults to the epoch clock
            python-can stamps received frames with, so that both directions interleave in logs.
        bus_factory: builds a fresh bus on the same link after a loss (None: retry `bus` itself).
        threaded_rebuild: run the factory on a helper thread (real time) or inline (lock-step).
        silence_timeout_s: no frame received for this long [s, caller's clock] is a lost link
            (a TCP gateway that stopped forwarding); None: silence is left to the drives' checks.
        name: the link's name in its status and log lines (default: the bus's channel_info).
        """
        if max_frames_per_poll < 1:
            raise ValueError(f"max_frames_per_poll must be >= 1, got {max_frames_per_poll}")
        if silence_timeout_s is not None and not silence_timeout_s > 0.0:
            raise ValueError(f"silence_timeout_s must be > 0 or None, got {silence_timeout_s!r}")
        self._bus = bus
        self.name = name or f"CAN {getattr(bus, 'channel_info', None) or type(bus).__name__}"
        self._factory = bus_factory
        self._threaded_rebuild = threaded_rebuild
        self._silence_timeout_s = silence_timeout_s
        self._backoff = Backoff()
        self._state: LinkState = LINK_CONNECTED
        self._error = ""
        self._bus_ok = True  # False from a failure until the bus (or its replacement) is tried again
        self._retry_at_s = 0.0  # when the next rebuild attempt is due [s, caller's clock]
        self._rebuild: Rebuild | None = None
        self._rebuild_started_s = 0.0
        self._now_s: float | None = None  # the latest poll's now_s (send has no clock of its own)
        self._last_rx_s: float | None = None
        self._logger = frame_logger
        self._max_frames = max_frames_per_poll
        self._log_clock = log_clock
        self._handlers: dict[int, FrameHandler] = {}
        self._cycle_hooks: list[Callable[[float], None]] = []
        self._unclaimed_observers: list[FrameHandler] = []
        # Objects the drives of this port share (one CANopen watch, one CiA 402 SYNC source),
        # by name: kept on the port rather than in a weak-keyed map, so that the port also
        # compiles to a native class (`make fast`; those have no weak references).
        self.shared: dict[str, object] = {}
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
        self.error_frames = 0
        self.link_losses = 0
        self.link_reconnects = 0
        self.bus_offs = 0
        self.controller_restarts = 0
        self.link_down_drops = 0  # frames not sent because the link was down
        self._link_status = LinkStatus(name=self.name, state=self._state)  # see link_status()

    @property
    def bus(self) -> can.BusABC:
        """The wrapped python-can bus (the latest one: a rebuild replaces it)."""
        return self._bus

    def link_status(self) -> LinkStatus:
        """connected / lost / reconnecting, what broke the link last, and its event counts.

        The same object as long as none of them changed (the loop asks every cycle; comparing
        is cheaper than building one, and a reader may tell "no news" by identity)."""
        last = self._link_status
        if (last.state != self._state or last.error != self._error or last.losses != self.link_losses
                or last.bus_offs != self.bus_offs or last.restarts != self.controller_restarts
                or last.reconnects != self.link_reconnects or last.name != self.name):
            last = self._link_status = LinkStatus(
                name=self.name, state=self._state, error=self._error, losses=self.link_losses,
                bus_offs=self.bus_offs, restarts=self.controller_restarts, reconnects=self.link_reconnects)
        return last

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

        now_s: the caller's time [s], given to the handlers as the receive time. While the link
        is down this only rebuilds it when an attempt is due.
        """
        self._now_s = now_s
        if self._closed:
            return
        if not self._bus_ok:
            self._advance_rebuild(now_s)
            if not self._bus_ok:
                return
        if not self._drain(now_s):
            return
        silence_s = self._silence_timeout_s
        if silence_s is None:
            return
        if self._last_rx_s is None:  # a rebuilt bus that is quiet but has not failed for that long
            if self._state != LINK_CONNECTED and now_s - self._retry_at_s > silence_s:
                self._connected()
        elif now_s - self._last_rx_s > silence_s:
            self._fail(f"receive: no frame for {now_s - self._last_rx_s:.2f} s (limit {silence_s:.2f} s)", now_s)

    def _drain(self, now_s: float) -> bool:
        """Read and dispatch what is pending; False if the link failed on the way."""
        bus = self._bus
        handlers = self._handlers
        logger = self._logger
        for _ in range(self._max_frames):
            try:
                msg = bus.recv(timeout=0)
            except LINK_ERRORS as exc:
                # A bus-off or unplugged adapter, a reset TCP connection: the link is down.
                self.recv_errors += 1
                self._fail(describe_error("receive", exc), now_s)
                return False
            if msg is None:
                return True
            self.rx_frames += 1
            self._last_rx_s = now_s
            if self._state != LINK_CONNECTED:
                self._connected()
            if logger is not None:
                self._log(msg)
            if msg.is_error_frame:
                self.ignored_frames += 1
                if self._on_error_frame(msg, now_s):
                    return False
                continue
            if msg.is_remote_frame or msg.is_extended_id:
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
        return True

    # ------------------------------------------------------------------ the link
    def _on_error_frame(self, msg: can.Message, now_s: float) -> bool:
        """Count an error frame; True if it failed the link (bus-off, error-passive)."""
        self.error_frames += 1
        event = read_error_frame(msg)
        if event.kind == "bus-off":
            self.bus_offs += 1
        elif event.kind == "restarted":
            self.controller_restarts += 1
            _LOG.warning("%s: %s", self.name, event.text)
        if event.fails_link:
            self._fail(event.text, now_s)
            return True
        return False

    def _fail(self, why: str, now_s: float | None) -> None:
        """The link is down: shut the bus down, drop every send, schedule a rebuild."""
        now_s = self._now_s if now_s is None else now_s
        first = self._state == LINK_CONNECTED
        if first:
            self.link_losses += 1
        self._error = why
        self._bus_ok = False
        self._state = LINK_LOST if first else LINK_RECONNECTING
        delay_s = self._backoff.take()
        self._retry_at_s = (now_s or 0.0) + delay_s
        if self._factory is not None:
            self._shutdown_bus()  # queued frames die with it: nothing stale goes out later
        log = _LOG.error if first else _LOG.info
        log("%s: link %s (%s); next attempt in %.1f s", self.name, self._state, why, delay_s)

    def _advance_rebuild(self, now_s: float) -> None:
        """Lost: start an attempt when due, or take over what a running attempt returned."""
        if self._rebuild is None:
            if now_s < self._retry_at_s:
                return
            self._state = LINK_RECONNECTING
            if self._factory is None:
                self._take_bus(self._bus, now_s)  # the same bus again (an interface that came back up)
                return
            self._rebuild = Rebuild(self._factory, threaded=self._threaded_rebuild, name=f"{self.name} rebuild")
            self._rebuild_started_s = now_s
        result = self._rebuild.result()
        if result is None:
            if now_s - self._rebuild_started_s < REBUILD_ATTEMPT_LIMIT_S:
                return  # still connecting on the helper thread: the loop goes on
            self._rebuild.abandon(join_s=0.0)  # wedged: a bus it still returns is shut down
            result = (None, TimeoutError(f"no bus after {REBUILD_ATTEMPT_LIMIT_S:.0f} s"))
        self._rebuild = None
        bus, error = result
        if bus is not None:
            self._take_bus(bus, now_s)
            return
        assert error is not None
        self._error = describe_error("rebuild", error)
        delay_s = self._backoff.take()
        self._retry_at_s = now_s + delay_s
        _LOG.info("%s: link reconnecting (%s); next attempt in %.1f s", self.name, self._error, delay_s)

    def _take_bus(self, bus: can.BusABC, now_s: float) -> None:
        """A bus to try: frames go out again; connected at its first frame (silence is timed from it)."""
        self._bus = bus
        self._bus_ok = True
        self._last_rx_s = None
        self._retry_at_s = now_s  # when the bus was taken: its quiet time counts from here

    def _connected(self) -> None:
        if self.link_losses:
            self.link_reconnects += 1
            _LOG.warning("%s: link connected again after %s; drives stay disarmed until re-armed",
                         self.name, self._error)
        self._state = LINK_CONNECTED
        self._backoff.reset()

    def _shutdown_bus(self) -> None:
        try:
            self._bus.shutdown()
        except Exception as exc:  # a dead bus may fail to shut down; it is dropped either way
            _LOG.debug("%s: shutdown of the failed bus: %s", self.name, exc)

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
        if not self._bus_ok:
            self.link_down_drops += 1
            return False
        msg.is_rx = False
        if not msg.timestamp:
            msg.timestamp = self._log_clock()
        try:
            self._bus.send(msg, timeout=0)
        except LINK_ERRORS as exc:
            # ENOBUFS (a stalled or overrun transmitter), a broken TCP connection, a vanished adapter.
            self.send_errors += 1
            self._fail(describe_error(f"send of 0x{msg.arbitration_id:03X}", exc), None)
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
            "error_frames": self.error_frames,
            "link_losses": self.link_losses,
            "link_reconnects": self.link_reconnects,
            "bus_offs": self.bus_offs,
            "controller_restarts": self.controller_restarts,
            "link_down_drops": self.link_down_drops,
        }

    def close(self) -> None:
        """Stop the frame logger (flushing its file) and shut the bus down; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._rebuild is not None:
            self._rebuild.abandon()
            self._rebuild = None
        if self._logger is not None:
            try:
                self._logger.stop()
            except Exception:
                _LOG.exception("stopping the CAN frame logger failed")
        if not self._bus_ok and self._factory is not None:
            return  # shut down when the link failed
        try:
            # Read what is still pending first: a TCP interface (socketcand) closed with unread
            # data resets the connection, and the peer may then drop the frames we sent last:
            # the zero and IDLE of the stop.
            for _ in range(self._max_frames):
                if self._bus.recv(timeout=0) is None:
                    break
        except LINK_ERRORS:
            pass  # nothing more to read: shut down all the same
        try:
            self._bus.shutdown()
        except LINK_ERRORS as exc:
            _LOG.warning("CAN bus shutdown failed: %s", exc)

    def _log(self, msg: can.Message) -> None:
        """Hand `msg` to the frame logger; a failing logger (disk full) never stops the loop."""
        assert self._logger is not None
        try:
            self._logger.on_message_received(msg)
        except Exception as exc:
            self.logger_errors += 1
            _LOG.debug("CAN frame logger failed: %s", exc)
