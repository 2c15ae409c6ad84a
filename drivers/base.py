"""The generic drive interface the control loop talks to.

The loop never knows which protocol it drives: it polls every `Port` (one physical link such
as a CAN bus or a serial port, shared by the drives on it), then reads each `WheelDrive`'s
latest feedback and status, and writes one wheel speed per drive. Every method here is
non-blocking; blocking bring-up waits are done by the caller, outside the loop, by polling.

Units: wheel angles in rad (continuous, unwrapped, mounting direction and gear applied),
wheel speeds in rad/s, times in s on the clock the caller passes in (`now_s`), which is the
daemon's monotonic clock in real time and the simulated clock in lock-step.

A link that fails (an unplugged adapter, a dropped socketcand connection, a bus-off, a vanished
serial port) never raises into the loop: the port reports it in `link_status()` and rebuilds
itself; the loop's supervisor turns a link that is not connected into a fault.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal, Protocol, runtime_checkable

LinkState = Literal["connected", "lost", "reconnecting"]
LINK_CONNECTED: Final = "connected"  # frames go out and come in
LINK_LOST: Final = "lost"  # failed; the first rebuild is not due yet
LINK_RECONNECTING: Final = "reconnecting"  # rebuilding (with backoff), not back yet


class DriveError(Exception):
    """A drive could not be brought up or reported a fault; the message names the axis."""


@dataclass(frozen=True, slots=True)
class WheelFeedback:
    """The latest encoder reading of one wheel."""

    angle_rad: float  # wheel angle, unwrapped, direction and gear applied
    speed_rad_s: float  # wheel speed as the drive estimates it
    stamp_s: float  # when it was received, on the caller's clock


@dataclass(frozen=True, slots=True)
class DriveStatus:
    """What a drive says about itself."""

    armed: bool  # accepts velocity commands (closed loop / operation enabled)
    state: str  # protocol state name, e.g. "CLOSED_LOOP_CONTROL", "IDLE", "UNKNOWN"
    error_code: int  # protocol error bits, 0 when none
    error_text: str  # human-readable error names, "" when none
    alive_stamp_s: float | None  # last heartbeat (or other proof of life) received, None if never
    info: str = ""  # what the drive says it is, e.g. "ODrive S1 (hardware 5.2.0), firmware 0.6.10"; "" if unknown
    # True when error_code is a definitive refusal of the current arming attempt: the drive refused
    # a bring-up step (e.g. a CiA 402 SDO abort), gave no answer to one after every retry, or is
    # not the device configured (a RoboClaw whose identity does not match). Waiting cannot clear
    # it, only a new request_enable once the cause is fixed: the caller fails arming at once and
    # reports this error before any consequence (missing heartbeat or feedback). Never true while
    # armed. Defaults to False, so drives that never refuse need not set it.
    refused: bool = False
    # Why the drive is known to have restarted since it was last asked to enable ("boot-up
    # frame", "encoder counts restarted at 0", ...), "" if it has not: its configuration and
    # position origin are gone, so it is fully brought up again by the next request_enable.
    rebooted: str = ""


@dataclass(frozen=True, slots=True)
class LinkStatus:
    """The state of one physical link (a CAN bus, a serial port), as its port reports it.

    Event counts only grow, so a reader that keeps the last value sees every event even when
    the link came back between two reads.
    """

    name: str  # what the link is, e.g. "CAN socketcand can0@127.0.0.1:29536", "serial /dev/ttyACM0"
    state: LinkState
    error: str = ""  # what broke it last ("send: BrokenPipeError: [Errno 32] Broken pipe"), "" if never
    losses: int = 0  # times the link was lost since the port was built
    bus_offs: int = 0  # CAN bus-off events (error frames) since the port was built
    restarts: int = 0  # CAN controller restarts after a bus-off (error frames) since the port was built
    reconnects: int = 0  # times the link was rebuilt and is back


LINK_OK: Final = LinkStatus(name="link", state="connected")
"""A link with nothing to report (ports that cannot fail, test fakes)."""


@runtime_checkable
class Port(Protocol):
    """One physical link shared by one or more drives."""

    def poll(self, now_s: float) -> None:
        """Take in every frame or reply that has arrived and hand it to its drive; never blocks."""
        ...

    def end_cycle(self, now_s: float) -> None:
        """Called once per control cycle after every drive wrote its command; never blocks.

        A CANopen link sends SYNC here (so drives see a stalled loop as missing SYNC), a serial
        link hands the cycle's commands to its I/O thread; links with nothing to do return.
        """
        ...

    def counters(self) -> dict[str, int]:
        """Error counters of the link, e.g. {"bad_frames": 0, "ignored_frames": 3, "send_errors": 0}."""
        ...

    def link_status(self) -> LinkStatus:
        """Whether the link works now, what broke it last, and its loss and bus-off counts."""
        ...

    def close(self) -> None:
        """Release the link."""
        ...


@runtime_checkable
class WheelDrive(Protocol):
    """One wheel's motor drive."""

    name: str  # "right" or "left"

    def request_enable(self, now_s: float) -> None:
        """Send the bring-up sequence (clear errors, velocity mode, closed loop); returns at once.

        The caller then polls the port and `status().armed` until it is true or a timeout passes,
        and gives up at once when `status().refused` is true.
        """
        ...

    def set_wheel_speed(self, wheel_speed_rad_s: float, now_s: float) -> None:
        """Command a wheel speed [rad/s]; non-finite values must never reach this method."""
        ...

    def feedback(self) -> WheelFeedback | None:
        """The latest encoder reading, or None if none has arrived yet."""
        ...

    def status(self) -> DriveStatus:
        """The drive's latest reported state and errors."""
        ...

    def disable(self, now_s: float) -> None:
        """Zero speed, then release the motor (IDLE / disable voltage); returns at once."""
        ...

    def forget_commands(self) -> None:
        """Drop any command queued but not yet sent (after a fault nothing stale may go out)."""
        ...
