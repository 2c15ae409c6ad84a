"""What a `RoboclawPort` knows about one controller address, shared by the control and I/O threads.

The control thread (the motors) and the port's I/O thread meet here, under the port's lock:
commands and bring-up requests go one way, samples, status bits and proofs of life the other.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Final, Literal

from drivers.roboclaw.protocol import CMD_READ_ENCODER_M1, CMD_READ_ENCODER_M2, EncoderUnwrapper

if TYPE_CHECKING:
    from drivers.roboclaw.motor import RoboclawMotor

__all__ = ["ENCODER_COMMANDS", "RESTART_MARGIN_COUNTS", "RESTART_WINDOW_COUNTS", "Channel", "Controller", "Sample",
           "Snapshot", "counts_restarted"]

_LOG = logging.getLogger("drivers.roboclaw.port")

RESTART_WINDOW_COUNTS: Final = 1024  # a controller that just reset reads its encoders within this of 0
RESTART_MARGIN_COUNTS: Final = 1024  # a step this much beyond what the speed explains is no motion
_U32: Final = 0xFFFF_FFFF

Channel = Literal["M1", "M2"]
ENCODER_COMMANDS: Final[dict[str, int]] = {"M1": CMD_READ_ENCODER_M1, "M2": CMD_READ_ENCODER_M2}


@dataclass(frozen=True, slots=True)
class Sample:
    """One wheel's encoder and speed, read in the same exchange."""

    count: int  # continuous (unwrapped) encoder count
    speed_counts_s: int
    stamp_s: float  # receive time on the port's clock


class Controller:
    """What the port knows about one controller address. Fields marked (L) are guarded by the port lock."""

    def __init__(self, address: int) -> None:
        self.address = address
        self.motors: dict[str, RoboclawMotor] = {}
        self.serial_timeout_s = 0.5
        self.expected_version = ""  # a part of its Read Version text (drivers.roboclaw.identity)
        # control thread -> I/O
        self.cmd: tuple[int, int] | None = None  # (L) latest (M1, M2) counts/s not yet sent
        self.cmd_epoch = 0  # (L) the port epoch the command was queued in
        self.bringup_requested = 0  # (L)
        # I/O -> control thread
        self.bringup_done = 0  # (L)
        self.unwrappers = {"M1": EncoderUnwrapper(), "M2": EncoderUnwrapper()}  # I/O side only
        self.samples: dict[str, Sample] = {}  # (L)
        self.status_bits: int | None = None  # (L)
        self.alive_stamp_s: float | None = None  # (L) last good reply
        self.port_lost = False  # (L)
        self.loss_count = 0  # (L)
        # Identity since the latest (re)open: nothing is sent to it but Read Version until `version` is set.
        self.version: str | None = None  # (L) its Read Version text once it matched
        self.identity_error: str | None = None  # (L) why the controller that answered is not this one
        self.restarts = 0  # (L) encoder counts seen restarting at 0 (a controller reset)
        self.last_read_s: dict[str, float] = {}  # I/O side only: each channel's last encoder read [s]

    def take_encoder(self, channel: str, raw: int, status: int, speeds: tuple[int, int] | None, stamp_s: float,
                     lock: threading.Lock, port_name: str) -> int:
        """I/O side: one good encoder reading -> the continuous count (every one counts toward
        unwrapping); a counter that restarted at 0 is counted in `restarts` and continued, no jump."""
        unwrapper = self.unwrappers[channel]
        speed = None if speeds is None else speeds[0] if channel == "M1" else speeds[1]
        if counts_restarted(self, channel, raw, speed, stamp_s):
            unwrapper.rebase_next()
            with lock:
                self.restarts += 1
            _LOG.error("%s: address 0x%02X %s: encoder counts restarted at 0 (the controller reset)", port_name,
                       self.address, channel)
        self.last_read_s[channel] = stamp_s
        return unwrapper.update(raw, status)


@dataclass(frozen=True, slots=True)
class Snapshot:
    """A consistent copy of one controller's shared fields, taken under the port lock."""

    samples: dict[str, Sample]
    status_bits: int | None
    alive_stamp_s: float | None
    bringup_done: int
    port_lost: bool
    loss_count: int
    version: str | None = None
    identity_error: str | None = None
    restarts: int = field(default=0)

    @staticmethod
    def of(ctl: Controller) -> Snapshot:
        """Copy `ctl`'s shared fields; the caller holds the port lock."""
        return Snapshot(dict(ctl.samples), ctl.status_bits, ctl.alive_stamp_s, ctl.bringup_done,
                         ctl.port_lost, ctl.loss_count, ctl.version, ctl.identity_error,
                         ctl.restarts)


def counts_restarted(ctl: Controller, channel: str, raw: int, speed_counts_s: int | None, stamp_s: float) -> bool:
    """True if this u32 encoder reading is a restarted counter: (about) 0, after a reading that
    four times the wheel's speed [counts/s] over the time since [s], plus a margin, cannot bridge.

    A RoboClaw that reset mid-run (a brown-out under load, or a logic supply that dipped) counts
    from 0 again (docs/drives.md §7).
    """
    last_raw = ctl.unwrappers[channel].last_raw
    last_s = ctl.last_read_s.get(channel)
    if last_raw is None or last_s is None:
        return False
    raw &= _U32
    if min(raw, -raw & _U32) > RESTART_WINDOW_COUNTS:
        return False
    step = ((raw - last_raw + (1 << 31)) & _U32) - (1 << 31)
    explained = 4.0 * abs(speed_counts_s or 0) * max(0.0, stamp_s - last_s) + RESTART_MARGIN_COUNTS
    return abs(step) > explained
