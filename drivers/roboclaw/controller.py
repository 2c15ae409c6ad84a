"""What a `RoboclawPort` knows about one controller address, shared by the control and I/O threads.

The control thread (the motors) and the port's I/O thread meet here, under the port's lock:
commands and bring-up requests go one way, samples, status bits and proofs of life the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Final, Literal

from drivers.roboclaw.protocol import CMD_READ_ENCODER_M1, CMD_READ_ENCODER_M2, EncoderUnwrapper

if TYPE_CHECKING:
    from drivers.roboclaw.motor import RoboclawMotor

__all__ = ["ENCODER_COMMANDS", "Channel", "Controller", "Sample", "Snapshot"]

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

    @staticmethod
    def of(ctl: Controller) -> Snapshot:
        """Copy `ctl`'s shared fields; the caller holds the port lock."""
        return Snapshot(dict(ctl.samples), ctl.status_bits, ctl.alive_stamp_s, ctl.bringup_done,
                         ctl.port_lost, ctl.loss_count, ctl.version, ctl.identity_error)
