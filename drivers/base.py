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

from typing import Protocol, runtime_checkable

from drivers.status import (
    LINK_CONNECTED,
    LINK_LOST,
    LINK_OK,
    LINK_RECONNECTING,
    DriveError,
    DriveStatus,
    LinkState,
    LinkStatus,
    WheelFeedback,
)

__all__ = [
    "LINK_CONNECTED", "LINK_LOST", "LINK_OK", "LINK_RECONNECTING", "DriveError", "DriveStatus", "LinkState",
    "LinkStatus", "Port", "WheelDrive", "WheelFeedback",
]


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
