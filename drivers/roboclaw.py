"""Basicmicro RoboClaw over packet serial: `RoboclawPort` (a `drivers.base.Port`) and `RoboclawMotor`.

Protocol facts (verified against the Basicmicro user manual and Basicmicro's own libraries; the
details are in drivers/roboclaw_protocol.py): packets are [address, command, big-endian data,
CRC16]; CRC16 is poly 0x1021, init 0 (CRC-16/XMODEM) over address + command + data; writes are
acknowledged with 0xFF and invalid packets get no answer; read requests are [address, command]
without CRC and the reply's CRC covers the sent address and command plus the reply data.
Command 14 sets the controller's serial timeout in 100 ms units (0..25.5 s, 0 disables): with no
packet for that long both motors stop. 16/17 return u32 count + status byte (bit0 underflow,
bit1 direction, bit2 overflow); 78 returns both u32 counts *without* a status byte, which is why
this driver reads 16 and 17; 79 returns both i32 speeds [counts/s] over the last 1/300 s;
108 averages over the last second (too slow for control, not used); 37 drives both motors with
signed speeds [i32 counts/s]; 90 returns the u32 status bits (current firmware).

One controller drives both wheels (M1 and M2); several controllers may share one port at
different addresses; two wheels on one port share one `RoboclawPort` (one serial connection).

Each control cycle, per controller, in this order:
  write 37 (both motors' latest speeds, 12 bytes + 1-byte ack),
  read 16 and/or 17 (2 + 7 bytes each, for the channels in use),
  read 79 (2 + 10 bytes),
  read 90 every `status_every` cycles (2 + 6 bytes; every 10th: a 100 ms "heartbeat").
That is 43 bytes = 3.7 ms of wire time at 115200 baud (4.4 ms on status cycles), plus the
turnaround of each of the 4 transactions (measured against the pty simulator: ~0.5 ms each, so
~5.7 ms per cycle), which fits a 10 ms cycle and its 9 ms budget. At 57600 the wire time alone is
7.5 ms: 100 Hz only just fits; at 38400 (11.2 ms) or below run the loop at 50 Hz or slower
(`control.rate_hz`). On a USB-serial adapter with a latency timer (FTDI: 16 ms by default) set
it to 1 ms, or 100 Hz is out of reach.

Threading: with a real port the exchange runs on this port's own I/O thread. `end_cycle` hands
the cycle's commands over and wakes it; `poll` only takes the latest values it received, with
their receive times on the injected clock. In lock-step (`threaded=False`, an in-process
transport) the same code runs synchronously: the write part in `end_cycle(now)`, the read part
in `poll(now)`, so feedback is sampled at `now` like a CAN drive's cyclic frames.

Failures never become values: a missing, short or CRC-failing reply or a NACK is counted and
retried within the cycle's budget (`budget_fraction` of the period); a wheel's feedback is
renewed only when its encoder and the speed reads both succeeded in the same exchange, so a run
of failures shows as aging feedback and the supervisor faults on it. A vanished port is a fault
at once (`armed` drops, state PORT_LOST); the port is reopened when it comes back, every command
queued before the loss is discarded, and the motors re-arm only through `request_enable`.

Units: wheel rad and rad/s outward; encoder counts and counts/s on the wire, through
counts_per_rev (quadrature counts per motor turn), gear_ratio (motor turns per wheel turn) and
direction (+1/-1).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final, Literal, TypeVar

from drivers.base import DriveStatus, WheelFeedback
from drivers.roboclaw_protocol import (
    CMD_READ_ENCODER_M1,
    CMD_READ_ENCODER_M2,
    CMD_READ_ISPEEDS,
    CMD_READ_STATUS,
    READ_REPLY_LENGTHS,
    BadReply,
    CrcMismatch,
    EncoderUnwrapper,
    Nack,
    NoReply,
    ShortReply,
    channel_error_mask,
    check_ack,
    decode_encoder,
    decode_speed_pair,
    decode_status,
    describe_status,
    encode_drive_speeds,
    encode_set_serial_timeout,
    read_request,
    wire_time_s,
)
from drivers.roboclaw_transport import PortLost, Transport

__all__ = ["DEFAULT_REPLY_MARGIN_S", "Channel", "RoboclawMotor", "RoboclawPort"]

_LOG = logging.getLogger(__name__)

Channel = Literal["M1", "M2"]
_ENCODER_COMMANDS: Final[dict[str, int]] = {"M1": CMD_READ_ENCODER_M1, "M2": CMD_READ_ENCODER_M2}

DEFAULT_REPLY_MARGIN_S: Final = 0.002  # controller turnaround + OS/USB latency beyond the wire time
_ACK_LEN: Final = 1
_MIN_SLACK_S: Final = 0.0005  # an attempt needs its wire time plus this much of the budget left
_T = TypeVar("_T")


class _Lost(Exception):
    """Internal: the port vanished during this exchange."""


@dataclass(frozen=True, slots=True)
class _Sample:
    count: int  # continuous (unwrapped) encoder count
    speed_counts_s: int
    stamp_s: float  # receive time on the port's clock


class _Controller:
    """What the port knows about one controller address. Fields marked (L) are guarded by the port lock."""

    def __init__(self, address: int) -> None:
        self.address = address
        self.motors: dict[str, RoboclawMotor] = {}
        self.serial_timeout_s = 0.5
        # control thread -> I/O
        self.cmd: tuple[int, int] | None = None  # (L) latest (M1, M2) counts/s not yet sent
        self.cmd_epoch = 0  # (L) the port epoch the command was queued in
        self.bringup_requested = 0  # (L)
        # I/O -> control thread
        self.bringup_done = 0  # (L)
        self.unwrappers = {"M1": EncoderUnwrapper(), "M2": EncoderUnwrapper()}  # I/O side only
        self.samples: dict[str, _Sample] = {}  # (L)
        self.status_bits: int | None = None  # (L)
        self.alive_stamp_s: float | None = None  # (L) last good reply
        self.port_lost = False  # (L)
        self.loss_count = 0  # (L)


class RoboclawPort:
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
        reopen_interval_s: how often a vanished port is retried [s].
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
        self._reopen_interval_s = reopen_interval_s
        self._controllers: dict[int, _Controller] = {}
        self._lock = threading.Lock()
        self._epoch = 0  # increments on every port loss: commands of older epochs are never sent
        self._lost = not transport.is_open
        self._last_reopen_s = -math.inf
        self._reads = 0
        self._sync_now_s = 0.0
        self._closed = False
        self._thread: threading.Thread | None = None
        self._io_failed = False  # the I/O thread died of an exception
        self._wake = threading.Event()
        self._stop = threading.Event()
        # counters (written by the exchange side only)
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
        self.exchanges = 0
        self.exchange_total_s = 0.0
        self.exchange_max_s = 0.0
        self.exchange_last_s = 0.0

    # --- wiring (before use) ---------------------------------------------------------------
    def _attach(self, motor: RoboclawMotor) -> _Controller:
        if self._thread is not None:
            raise RuntimeError("attach every motor before the port is used")
        ctl = self._controllers.get(motor.address)
        if ctl is None:
            ctl = self._controllers[motor.address] = _Controller(motor.address)
        if motor.channel in ctl.motors:
            raise ValueError(f"{motor.name}: address 0x{motor.address:02X} {motor.channel} is already used by "
                             f"{ctl.motors[motor.channel].name}")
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
                snapshot = _Snapshot.of(ctl)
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
        if self._thread is None:
            self._thread = threading.Thread(target=self._io_thread, name=f"{self.name}-io", daemon=True)
            self._thread.start()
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
            "encoder_wraps": sum(u.wraps for c in self._controllers.values() for u in c.unwrappers.values()),
            "encoder_status_mismatches": sum(
                u.mismatches for c in self._controllers.values() for u in c.unwrappers.values()
            ),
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
        if self._thread is not None:
            self._thread.join(2.0)
        if self._transport.is_open:
            for ctl in self._controllers.values():
                try:
                    self._transact(ctl, encode_drive_speeds(ctl.address, 0, 0), _ACK_LEN, _ack, math.inf, 1)
                except _Lost:
                    break
        self._transport.close()

    # --- commands from the motors (control thread) --------------------------------------------
    def _request_bringup(self, ctl: _Controller) -> int:
        with self._lock:
            ctl.bringup_requested += 1
            return ctl.bringup_requested

    def _forget(self, ctl: _Controller) -> None:
        with self._lock:
            ctl.cmd = None

    # --- the exchange ----------------------------------------------------------------------
    def _now(self) -> float:
        return self._clock() if self.threaded else self._sync_now_s

    def _deadline(self) -> float:
        return self._clock() + self._budget_s if self.threaded else math.inf

    def _run_sync(self, phase: Callable[[float], None]) -> None:
        try:
            if self._lost and not self._try_reopen():
                return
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
        if now - self._last_reopen_s < self._reopen_interval_s:
            return False
        self._last_reopen_s = now
        if not self._transport.reopen():
            return False
        self._lost = False
        self.reopens += 1
        with self._lock:
            for ctl in self._controllers.values():
                ctl.port_lost = False
        _LOG.warning("%s: serial port is back; drives stay disarmed until re-armed", self.name)
        return True

    def _on_lost(self, why: str) -> None:
        self._lost = True
        self._last_reopen_s = self._now()
        self.port_lost_events += 1
        with self._lock:
            self._epoch += 1  # nothing queued before the loss may go out after the reopen
            for ctl in self._controllers.values():
                ctl.cmd = None
                ctl.bringup_done = ctl.bringup_requested  # a pending bring-up is cancelled, not replayed
                ctl.port_lost = True
                ctl.loss_count += 1
        _LOG.error("%s: serial port lost (%s): fault; reopening every %.1f s", self.name, why,
                   self._reopen_interval_s)

    def _transact(
        self, ctl: _Controller, request: bytes, reply_len: int, decode: Callable[[int, bytes], _T],
        deadline_s: float, attempts: int | None = None,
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
                reply = self._transport.exchange(request, reply_len, timeout_s)
            except PortLost as exc:
                self._on_lost(str(exc))
                raise _Lost from exc
            self.tx_packets += 1
            try:
                value = decode(ctl.address, reply)
            except NoReply:
                self.no_replies += 1
                continue
            except ShortReply:
                self.short_replies += 1
                continue
            except CrcMismatch:
                self.crc_errors += 1
                continue
            except Nack:
                self.nacks += 1
                continue
            except BadReply:
                self.short_replies += 1
                continue
            self.rx_replies += 1
            stamp = self._now()
            with self._lock:
                ctl.alive_stamp_s = stamp
            return value
        return None

    def _write_phase(self, deadline_s: float) -> None:
        for ctl in self._controllers.values():
            with self._lock:
                cmd, epoch, ctl.cmd = ctl.cmd, ctl.cmd_epoch, None
                wanted, done = ctl.bringup_requested, ctl.bringup_done
            if cmd is not None and epoch != self._epoch:
                self.stale_commands += 1
                cmd = None
            if wanted > done:
                ok = self._transact(ctl, encode_set_serial_timeout(ctl.address, ctl.serial_timeout_s), _ACK_LEN,
                                    _ack, deadline_s) is not None
                ok = ok and self._read_status(ctl, deadline_s)
                ok = ok and self._transact(ctl, encode_drive_speeds(ctl.address, 0, 0), _ACK_LEN, _ack,
                                           deadline_s) is not None
                if ok:
                    with self._lock:
                        ctl.bringup_done = max(ctl.bringup_done, wanted)
                continue  # this cycle's command predates the bring-up: the zero just sent stands
            if cmd is not None:
                self._transact(ctl, encode_drive_speeds(ctl.address, *cmd), _ACK_LEN, _ack, deadline_s)

    def _read_status(self, ctl: _Controller, deadline_s: float) -> bool:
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
            encoders: dict[str, tuple[int, int]] = {}
            for channel in ctl.motors:
                cmd = _ENCODER_COMMANDS[channel]
                got = self._transact(ctl, read_request(ctl.address, cmd), READ_REPLY_LENGTHS[cmd],
                                     _encoder_decoder(cmd), deadline_s)
                if got is not None:
                    encoders[channel] = got
            speeds = self._transact(ctl, read_request(ctl.address, CMD_READ_ISPEEDS),
                                    READ_REPLY_LENGTHS[CMD_READ_ISPEEDS], _ispeeds, deadline_s)
            stamp = self._now()
            samples: dict[str, _Sample] = {}
            for channel, (raw, enc_status) in encoders.items():
                count = ctl.unwrappers[channel].update(raw, enc_status)  # every good reading counts toward unwrapping
                if speeds is not None:
                    speed = speeds[0] if channel == "M1" else speeds[1]
                    samples[channel] = _Sample(count, speed, stamp)
            with self._lock:
                ctl.samples.update(samples)
            if self._reads % self._status_every == 0:
                self._read_status(ctl, deadline_s)


def _ack(address: int, reply: bytes) -> bool:
    check_ack(reply)
    return True


def _ispeeds(address: int, reply: bytes) -> tuple[int, int]:
    return decode_speed_pair(address, CMD_READ_ISPEEDS, reply)


def _encoder_decoder(command: int) -> Callable[[int, bytes], tuple[int, int]]:
    def decode(address: int, reply: bytes) -> tuple[int, int]:
        return decode_encoder(address, command, reply)

    return decode


@dataclass(frozen=True, slots=True)
class _Snapshot:
    """A consistent copy of one controller's shared fields, taken under the port lock."""

    samples: dict[str, _Sample]
    status_bits: int | None
    alive_stamp_s: float | None
    bringup_done: int
    port_lost: bool
    loss_count: int

    @staticmethod
    def of(ctl: _Controller) -> _Snapshot:
        return _Snapshot(dict(ctl.samples), ctl.status_bits, ctl.alive_stamp_s, ctl.bringup_done,
                         ctl.port_lost, ctl.loss_count)


_NEVER_SEEN = DriveStatus(armed=False, state="UNKNOWN", error_code=0, error_text="", alive_stamp_s=None)


class RoboclawMotor:
    """One RoboClaw motor channel driving one wheel; implements `drivers.base.WheelDrive`.

    Every method returns at once: the speed set in a cycle goes out at the port's `end_cycle`,
    feedback and status come in at the port's `poll`.

    armed: true once the bring-up started by `request_enable` (14 serial timeout, 90 status,
    37 zero speeds) was acknowledged and while no error bit of this channel is set; it drops on
    an error bit, on `disable`, and on a port loss, and comes back only through request_enable.
    Speeds set while not armed go out as zero.
    """

    def __init__(
        self,
        name: str,
        port: RoboclawPort,
        address: int,
        channel: Channel,
        counts_per_rev: int,
        gear_ratio: float = 1.0,
        direction: int = 1,
        serial_timeout_s: float = 0.5,
    ) -> None:
        """name: the wheel ("right" or "left"); address: 0x80..0x87; channel: "M1" or "M2".

        counts_per_rev: quadrature encoder counts per motor turn; gear_ratio: motor turns per
        wheel turn; direction: +1 if positive counts drive the wheel forward, -1 if mirrored;
        serial_timeout_s: the controller's own timeout [s] set at bring-up (0.1..25.5).
        """
        if not 0x80 <= address <= 0x87:
            raise ValueError(f"{name}: RoboClaw address must be 0x80..0x87, got 0x{address:X}")
        if channel not in ("M1", "M2"):
            raise ValueError(f"{name}: channel must be 'M1' or 'M2', got {channel!r}")
        if counts_per_rev < 1:
            raise ValueError(f"{name}: counts_per_rev must be >= 1, got {counts_per_rev}")
        if not (math.isfinite(gear_ratio) and gear_ratio > 0.0):
            raise ValueError(f"{name}: gear_ratio must be finite and > 0, got {gear_ratio!r}")
        if direction not in (1, -1):
            raise ValueError(f"{name}: direction must be +1 or -1, got {direction!r}")
        if not 0.1 <= serial_timeout_s <= 25.5:
            raise ValueError(f"{name}: serial_timeout_s must be 0.1..25.5 s, got {serial_timeout_s!r}")
        self.name = name
        self.address = address
        self.channel: Channel = channel
        self.counts_per_rev = counts_per_rev
        self.gear_ratio = float(gear_ratio)
        self.direction = direction
        self.serial_timeout_s = serial_timeout_s
        self._counts_s_per_rad_s = counts_per_rev * self.gear_ratio * direction / (2.0 * math.pi)
        self._rad_per_count = 1.0 / self._counts_s_per_rad_s
        self._error_mask = channel_error_mask(channel)
        self._port = port
        self._ctl = port._attach(self)
        self._cmd_counts_s: int | None = None
        self._origin: int | None = None
        self._last_sample: _Sample | None = None
        self._feedback: WheelFeedback | None = None
        self._status = _NEVER_SEEN
        self._enable_requested = False
        self._enable_gen = 0
        self._enable_loss_count = 0
        self._armed = False

    # --- WheelDrive ----------------------------------------------------------------------------
    def request_enable(self, now_s: float) -> None:
        """Queue the bring-up (serial timeout, status read, zero speeds); armed follows its acks."""
        self._enable_gen = self._port._request_bringup(self._ctl)
        self._enable_requested = True
        self._enable_loss_count = self._ctl.loss_count
        self._armed = False
        self._cmd_counts_s = 0

    def set_wheel_speed(self, wheel_speed_rad_s: float, now_s: float) -> None:
        """Command a wheel speed [rad/s] = counts/s * 2π / (counts_per_rev * gear * dir); zero unless armed."""
        if not math.isfinite(wheel_speed_rad_s):
            raise ValueError(f"{self.name}: wheel speed must be finite, got {wheel_speed_rad_s!r}")
        self._cmd_counts_s = round(wheel_speed_rad_s * self._counts_s_per_rad_s) if self._armed else 0

    def feedback(self) -> WheelFeedback | None:
        """Latest wheel angle [rad] (from the first reading), speed [rad/s] and receive time [s]."""
        return self._feedback

    def status(self) -> DriveStatus:
        """armed, state (UNKNOWN, DISARMED, ARMING, SPEED_CONTROL, ERROR, PORT_LOST), this channel's
        error bits and names, and the time of the controller's last good reply [s]."""
        return self._status

    def disable(self, now_s: float) -> None:
        """Zero speed (RoboClaw has no idle state in speed mode: zero holds the motor) and disarm."""
        self._drop_enable()
        self._cmd_counts_s = 0

    def forget_commands(self) -> None:
        """Drop this cycle's speed and the controller's command not yet sent (both motors: one packet)."""
        self._cmd_counts_s = None
        self._port._forget(self._ctl)

    # --- RoboClaw extras ----------------------------------------------------------------------
    def counts_per_s(self, wheel_speed_rad_s: float) -> int:
        """The command 37 value [counts/s] for a wheel speed [rad/s]."""
        return round(wheel_speed_rad_s * self._counts_s_per_rad_s)

    # --- port side -----------------------------------------------------------------------------
    def _take_command(self) -> int | None:
        cmd, self._cmd_counts_s = self._cmd_counts_s, None
        return cmd

    def _take(self, snap: _Snapshot) -> None:
        sample = snap.samples.get(self.channel)
        if sample is not None and sample is not self._last_sample:
            self._last_sample = sample
            if self._origin is None:
                self._origin = sample.count
            self._feedback = WheelFeedback(
                angle_rad=(sample.count - self._origin) * self._rad_per_count,
                speed_rad_s=sample.speed_counts_s * self._rad_per_count,
                stamp_s=sample.stamp_s,
            )
        errors = (snap.status_bits or 0) & self._error_mask
        if self._enable_requested:
            if snap.loss_count != self._enable_loss_count or (self._armed and errors):
                self._drop_enable()
            elif not self._armed and snap.bringup_done >= self._enable_gen and not errors:
                self._armed = True
        if snap.alive_stamp_s is None and not snap.port_lost:
            self._status = _NEVER_SEEN
            return
        if snap.port_lost:
            state = "PORT_LOST"
        elif errors:
            state = "ERROR"
        elif self._armed:
            state = "SPEED_CONTROL"
        elif self._enable_requested:
            state = "ARMING"
        else:
            state = "DISARMED"
        st = self._status
        if (st.armed, st.state, st.error_code, st.alive_stamp_s) != (self._armed, state, errors, snap.alive_stamp_s):
            self._status = DriveStatus(
                armed=self._armed,
                state=state,
                error_code=errors,
                error_text=describe_status(errors) if errors else ("serial port lost" if snap.port_lost else ""),
                alive_stamp_s=snap.alive_stamp_s,
            )

    def _drop_enable(self) -> None:
        self._enable_requested = False
        self._armed = False
