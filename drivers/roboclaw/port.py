"""`RoboclawPort`: one serial connection to one or more RoboClaws, a `drivers.base.Port`, and its I/O.

Each control cycle it runs one exchange per controller (write 37, read 16/17, 79, 90 every
`status_every` cycles; budget and failure rules: `drivers.roboclaw`), after each (re)open first
the identity check (`drivers.roboclaw.identity`): on its own I/O thread with a real port, inline
in lock-step (`threaded=False`). The motors meet it through `drivers.roboclaw.controller`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Final, TypeVar

from drivers.roboclaw import identity, replies
from drivers.roboclaw.controller import ENCODER_COMMANDS, Controller, Sample, Snapshot
from drivers.roboclaw.link import LinkReporting, SerialLink
from drivers.roboclaw.protocol import (
    CMD_READ_ISPEEDS,
    CMD_READ_STATUS,
    READ_REPLY_LENGTHS,
    BadReply,
    CrcMismatch,
    Nack,
    NoReply,
    decode_status,
    encode_drive_speeds,
    encode_set_serial_timeout,
    read_request,
    version_reply_complete,
    wire_time_s,
)
from drivers.roboclaw.transport import PortLost, Transport

if TYPE_CHECKING:
    from drivers.roboclaw.motor import RoboclawMotor

__all__ = ["DEFAULT_REPLY_MARGIN_S", "RoboclawPort"]

_LOG = logging.getLogger(__name__)

DEFAULT_REPLY_MARGIN_S: Final = 0.002  # controller turnaround + OS/USB latency beyond the wire time
_ACK_LEN: Final = 1
_MIN_SLACK_S: Final = 0.0005  # an attempt needs its wire time plus this much of the budget left
_T = TypeVar("_T")


class _Lost(Exception):
    """Internal: the port vanished during this exchange."""


class RoboclawPort(LinkReporting):
    """One serial connection to one or more RoboClaws; implements `drivers.base.Port`.

    Build it, create the `RoboclawMotor`s on it, then use it; the I/O thread (threaded mode)
    starts at the first `end_cycle`.
    """

    def __init__(
        self,
        transport: Transport,
        baudrate: int,
        *,
        period_s: float = 0.01,
        threaded: bool = True,
        clock: Callable[[], float] = time.monotonic,
        budget_fraction: float = 0.9,
        reply_margin_s: float = DEFAULT_REPLY_MARGIN_S,
        max_attempts: int = 3,
        status_every: int = 10,
        reopen_interval_s: float = 0.2,
        name: str = "roboclaw",
    ) -> None:
        """transport: the serial link (owned from now on).
        baudrate: the line's baud rate [bit/s], sizing the reply timeouts.
        period_s: the control period [s]; one exchange may use budget_fraction of it.
        threaded: run the exchange on an I/O thread (real ports) or inline (lock-step).
        clock: stamps replies [s] in threaded mode (the daemon's monotonic clock).
        reply_margin_s: added to each exchange's wire time to make its reply timeout [s].
        max_attempts: tries per transaction within the budget.
        status_every: read the status (90) once every this many cycles.
        reopen_interval_s: when a vanished port is first retried [s]; then doubling to 2 s.
        """
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        if not 0.0 < budget_fraction <= 1.0:
            raise ValueError(f"budget_fraction must be in (0, 1], got {budget_fraction!r}")
        if max_attempts < 1 or status_every < 1:
            raise ValueError("max_attempts and status_every must be >= 1")
        self.name = name
        self._transport = transport
        self.baudrate = baudrate
        self.period_s = period_s
        self.threaded = threaded
        self._clock = clock
        self._budget_s = budget_fraction * period_s
        self._margin_s = reply_margin_s
        self._max_attempts = max_attempts
        self._status_every = status_every
        self._link = SerialLink(reopen_interval_s, open_now=transport.is_open)
        self._controllers: dict[int, Controller] = {}
        self._lock = threading.Lock()
        self._epoch = 0  # increments on every port loss: commands of older epochs are never sent
        self._lost = not transport.is_open
        self._reads = 0
        self._sync_now_s = 0.0
        self._closed = False
        self._worker: threading.Thread | None = None
        self._io_failed = False  # the I/O thread died of an exception
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._init_counters()

    def _init_counters(self) -> None:
        """Zero the traffic and failure counters (written by the exchange side only)."""
        self.tx_packets = 0
        self.rx_replies = 0
        self.crc_errors = 0
        self.short_replies = 0
        self.no_replies = 0
        self.nacks = 0
        self.retries = 0
        self.budget_exhausted = 0
        self.port_lost_events = 0
        self.reopens = 0
        self.stale_commands = 0
        self.io_errors = 0
        self.identity_mismatches = 0
        self.exchanges = 0
        self.exchange_total_s = 0.0
        self.exchange_max_s = 0.0
        self.exchange_last_s = 0.0

    # --- wiring (before use) ---------------------------------------------------------------
    def _attach(self, motor: RoboclawMotor) -> Controller:
        if self._worker is not None:
            raise RuntimeError("attach every motor before the port is used")
        ctl = self._controllers.get(motor.address)
        if ctl is None:
            ctl = self._controllers[motor.address] = Controller(motor.address)
        if motor.channel in ctl.motors:
            raise ValueError(f"{motor.name}: address 0x{motor.address:02X} {motor.channel} is already used by "
                             f"{ctl.motors[motor.channel].name}")
        if ctl.motors and motor.expected_version != ctl.expected_version:
            raise ValueError(f"{motor.name}: the motors of controller 0x{motor.address:02X} expect different "
                             f"versions ({ctl.expected_version!r}, {motor.expected_version!r})")
        ctl.expected_version = motor.expected_version
        ctl.motors[motor.channel] = motor
        # Both motors of one controller share its timeout: the shorter one wins.
        ctl.serial_timeout_s = min(m.serial_timeout_s for m in ctl.motors.values())
        return ctl

    # --- Port --------------------------------------------------------------------------------
    def poll(self, now_s: float) -> None:
        """Hand each motor the latest values (lock-step: read the controllers now first)."""
        if not self.threaded and not self._closed:
            self._sync_now_s = now_s
            self._run_sync(self._read_phase)
        for ctl in self._controllers.values():
            with self._lock:
                snapshot = Snapshot.of(ctl)
            for motor in ctl.motors.values():
                motor._take(snapshot)

    def end_cycle(self, now_s: float) -> None:
        """Queue the motors' commands of this cycle (one 37 packet per controller) and run the exchange."""
        if self._closed:
            return
        with self._lock:
            for ctl in self._controllers.values():
                speeds = {ch: m._take_command() for ch, m in ctl.motors.items()}
                if all(v is None for v in speeds.values()):
                    continue  # nothing commanded this cycle: nothing is repeated
                # A channel without a wheel is held at zero.
                ctl.cmd = (speeds.get("M1") or 0, speeds.get("M2") or 0)
                ctl.cmd_epoch = self._epoch
        if not self.threaded:
            self._sync_now_s = now_s
            self._run_sync(self._write_phase)
            return
        if self._io_failed:
            # The I/O thread died (its exception went to threading.excepthook): exchange on this
            # thread from now on, so that the zero and disarm of the stop that follows go out.
            self._run_sync(self._write_phase)
            return
        if self._worker is None:
            self._worker = threading.Thread(target=self._io_thread, name=f"{self.name}-io", daemon=True)
            self._worker.start()
        self._wake.set()

    def counters(self) -> dict[str, int]:
        """Serial traffic and failures since construction [packets or events]."""
        return {
            "serial_tx_packets": self.tx_packets,
            "serial_rx_replies": self.rx_replies,
            "serial_crc_errors": self.crc_errors,
            "serial_short_replies": self.short_replies,
            "serial_no_replies": self.no_replies,
            "serial_nacks": self.nacks,
            "serial_retries": self.retries,
            "serial_budget_exhausted": self.budget_exhausted,
            "serial_port_lost": self.port_lost_events,
            "serial_reopens": self.reopens,
            "serial_stale_commands": self.stale_commands,
            "serial_io_errors": self.io_errors,
            "serial_identity_mismatches": self.identity_mismatches,
            "encoder_wraps": sum(u.wraps for c in self._controllers.values() for u in c.unwrappers.values()),
            "encoder_status_mismatches": sum(u.mismatches for c in self._controllers.values()
                                             for u in c.unwrappers.values()),
        }

    def exchange_stats(self) -> dict[str, float]:
        """Threaded mode: per-cycle exchange time [s]: count, mean, max, last."""
        n = self.exchanges
        return {
            "count": float(n),
            "mean_s": self.exchange_total_s / n if n else 0.0,
            "max_s": self.exchange_max_s,
            "last_s": self.exchange_last_s,
        }

    def close(self) -> None:
        """Stop the I/O thread, command zero speed to every controller, close the port; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._wake.set()
        if self._worker is not None:
            self._worker.join(2.0)
        if self._transport.is_open:
            for ctl in self._controllers.values():
                try:
                    self._transact(ctl, encode_drive_speeds(ctl.address, 0, 0), _ACK_LEN, replies.ack, math.inf, 1)
                except _Lost:
                    break
        self._transport.close()

    # --- commands from the motors (control thread) --------------------------------------------
    def _request_bringup(self, ctl: Controller) -> int:
        with self._lock:
            ctl.identity_error = None  # asked to arm: read the version again (a mismatch stays one)
            ctl.bringup_requested += 1
            return ctl.bringup_requested

    def _forget(self, ctl: Controller) -> None:
        with self._lock:
            ctl.cmd = None

    # --- the exchange ----------------------------------------------------------------------
    def _now(self) -> float:
        return self._clock() if self.threaded else self._sync_now_s

    def _run_sync(self, phase: Callable[[float], None]) -> None:
        try:
            if self._lost and not self._try_reopen():
                return
            self._identify(math.inf)
            phase(math.inf)
        except _Lost:
            pass
        except Exception:
            self.io_errors += 1
            _LOG.exception("%s: exchange failed", self.name)

    def _io_thread(self) -> None:
        try:
            self._run()
        except BaseException:
            self._io_failed = True  # set before the exception reaches threading.excepthook
            raise

    def _run(self) -> None:
        while not self._stop.is_set():
            if not self._wake.wait(0.1):
                continue
            self._wake.clear()
            if self._stop.is_set():
                return
            start = self._clock()
            deadline = start + self._budget_s
            try:
                if self._lost and not self._try_reopen():
                    continue
                self._identify(deadline)
                self._write_phase(deadline)
                self._read_phase(deadline)
            except _Lost:
                continue
            except Exception:
                self.io_errors += 1
                _LOG.exception("%s: exchange failed", self.name)
                continue
            took = self._clock() - start
            self.exchanges += 1
            self.exchange_total_s += took
            self.exchange_last_s = took
            self.exchange_max_s = max(self.exchange_max_s, took)

    def _try_reopen(self) -> bool:
        now = self._now()
        if not self._link.due(now):
            return False
        if not self._transport.reopen():
            return self._link.failed(now)
        self._lost = False
        self._link.back()
        self.reopens += 1
        with self._lock:
            for ctl in self._controllers.values():
                ctl.port_lost = False
                ctl.version = ctl.identity_error = None  # whatever answers now proves itself again
        _LOG.warning("%s: serial port is back; drives stay disarmed until re-armed", self.name)
        return True

    def _on_lost(self, why: str) -> None:
        self._lost = True
        delay_s = self._link.lost(why, self._now())
        self.port_lost_events += 1
        with self._lock:
            self._epoch += 1  # nothing queued before the loss may go out after the reopen
            for ctl in self._controllers.values():
                ctl.cmd = None
                ctl.bringup_done = ctl.bringup_requested  # a pending bring-up is cancelled, not replayed
                ctl.port_lost = True
                ctl.loss_count += 1
        _LOG.error("%s: serial port lost (%s): fault; reopening in %.1f s (then backing off)", self.name, why,
                   delay_s)

    def _transact(
        self, ctl: Controller, request: bytes, reply_len: int, decode: Callable[[int, bytes], _T],
        deadline_s: float, attempts: int | None = None, complete: Callable[[bytes], bool] | None = None,
    ) -> _T | None:
        """One transaction with retries inside the deadline; the decoded value or None.

        An attempt starts only if at least its wire time is left before the deadline, and its
        reply timeout (wire time + margin) is cut to what is left, so that one slow cycle cannot
        delay the next by more than the margin.
        """
        wire_s = wire_time_s(len(request) + reply_len, self.baudrate)
        full_timeout_s = wire_s + self._margin_s
        for attempt in range(attempts or self._max_attempts):
            timeout_s = full_timeout_s
            if self.threaded:
                left_s = deadline_s - self._clock()
                if left_s < wire_s + _MIN_SLACK_S:
                    self.budget_exhausted += 1
                    return None
                timeout_s = min(full_timeout_s, left_s)
            if attempt:
                self.retries += 1
            try:
                reply = (self._transport.exchange(request, reply_len, timeout_s) if complete is None
                         else self._transport.exchange(request, reply_len, timeout_s, complete))
            except PortLost as exc:
                self._on_lost(str(exc))
                raise _Lost from exc
            self.tx_packets += 1
            try:
                value = decode(ctl.address, reply)
            except BadReply as exc:
                self._count_bad_reply(exc)
                continue
            self.rx_replies += 1
            stamp = self._now()
            with self._lock:
                ctl.alive_stamp_s = stamp
            return value
        return None

    def _identify(self, deadline_s: float) -> None:
        """Read Version from each controller not identified since the latest open (drivers.roboclaw.identity)."""
        for ctl in self._controllers.values():
            def read(ctl: Controller = ctl) -> str | None:
                return self._transact(ctl, identity.version_request(ctl.address), identity.VERSION_REPLY_MAX,
                                      replies.version, deadline_s, complete=version_reply_complete)

            self.identity_mismatches += identity.identify(ctl, read, self._lock, self.name) is False

    def _count_bad_reply(self, exc: BadReply) -> None:
        if isinstance(exc, NoReply):
            self.no_replies += 1
        elif isinstance(exc, CrcMismatch):
            self.crc_errors += 1
        elif isinstance(exc, Nack):
            self.nacks += 1
        else:  # ShortReply, or any other reply that cannot be used
            self.short_replies += 1

    def _write_phase(self, deadline_s: float) -> None:
        for ctl in self._controllers.values():
            with self._lock:
                cmd, epoch, ctl.cmd = ctl.cmd, ctl.cmd_epoch, None
                wanted, done, identified = ctl.bringup_requested, ctl.bringup_done, ctl.version is not None
            if not identified:
                continue  # not identified since the latest open: nothing but Read Version goes to it
            if cmd is not None and epoch != self._epoch:
                self.stale_commands += 1
                cmd = None
            if wanted > done:
                ok = self._transact(ctl, encode_set_serial_timeout(ctl.address, ctl.serial_timeout_s), _ACK_LEN,
                                    replies.ack, deadline_s) is not None
                ok = ok and self._read_status(ctl, deadline_s)
                ok = ok and self._transact(ctl, encode_drive_speeds(ctl.address, 0, 0), _ACK_LEN, replies.ack,
                                           deadline_s) is not None
                if ok:
                    with self._lock:
                        ctl.bringup_done = max(ctl.bringup_done, wanted)
                continue  # this cycle's command predates the bring-up: the zero just sent stands
            if cmd is not None:
                self._transact(ctl, encode_drive_speeds(ctl.address, *cmd), _ACK_LEN, replies.ack, deadline_s)

    def _read_status(self, ctl: Controller, deadline_s: float) -> bool:
        bits = self._transact(ctl, read_request(ctl.address, CMD_READ_STATUS), READ_REPLY_LENGTHS[CMD_READ_STATUS],
                              decode_status, deadline_s)
        if bits is None:
            return False
        with self._lock:
            ctl.status_bits = bits
        return True

    def _read_phase(self, deadline_s: float) -> None:
        self._reads += 1
        for ctl in self._controllers.values():
            if ctl.version is None:  # read without the lock: only this (exchange) side writes it
                continue
            encoders: dict[str, tuple[int, int]] = {}
            for channel in ctl.motors:
                cmd = ENCODER_COMMANDS[channel]
                got = self._transact(ctl, read_request(ctl.address, cmd), READ_REPLY_LENGTHS[cmd],
                                     replies.encoder_decoder(cmd), deadline_s)
                if got is not None:
                    encoders[channel] = got
            speeds = self._transact(ctl, read_request(ctl.address, CMD_READ_ISPEEDS),
                                    READ_REPLY_LENGTHS[CMD_READ_ISPEEDS], replies.ispeeds, deadline_s)
            stamp = self._now()
            samples: dict[str, Sample] = {}
            for channel, (raw, enc_status) in encoders.items():
                count = ctl.take_encoder(channel, raw, enc_status, speeds, stamp, self._lock, self.name)
                if speeds is not None:
                    speed = speeds[0] if channel == "M1" else speeds[1]
                    samples[channel] = Sample(count, speed, stamp)
            with self._lock:
                ctl.samples.update(samples)
            if self._reads % self._status_every == 0:
                self._read_status(ctl, deadline_s)

