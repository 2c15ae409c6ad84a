"""The plain values drives report: wheel feedback, drive status, link status (see drivers.base).

Kept apart from the Protocols of drivers.base so that they compile to native classes (`make
fast`: mypyc keeps runtime-checkable Protocols as Python classes); drivers.base re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

LinkState = Literal["connected", "lost", "reconnecting"]
LINK_CONNECTED: Final = "connected"  # frames go out and come in
LINK_LOST: Final = "lost"  # failed; the first rebuild is not due yet
LINK_RECONNECTING: Final = "reconnecting"  # rebuilding (with backoff), not back yet


class DriveError(Exception):
    """A drive could not be brought up or reported a fault; the message names the axis."""


@dataclass(init=False, frozen=True, slots=True)
class WheelFeedback:
    """The latest encoder reading of one wheel."""

    angle_rad: float  # wheel angle, unwrapped, direction and gear applied
    speed_rad_s: float  # wheel speed as the drive estimates it
    stamp_s: float  # when it was received, on the caller's clock

    def __init__(self, angle_rad: float, speed_rad_s: float, stamp_s: float) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        object.__setattr__(self, "angle_rad", angle_rad)
        object.__setattr__(self, "speed_rad_s", speed_rad_s)
        object.__setattr__(self, "stamp_s", stamp_s)


@dataclass(init=False, frozen=True, slots=True)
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

    def __init__(self, armed: bool, state: str, error_code: int, error_text: str,
                 alive_stamp_s: float | None, info: str = "", refused: bool = False, rebooted: str = "") -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        object.__setattr__(self, "armed", armed)
        object.__setattr__(self, "state", state)
        object.__setattr__(self, "error_code", error_code)
        object.__setattr__(self, "error_text", error_text)
        object.__setattr__(self, "alive_stamp_s", alive_stamp_s)
        object.__setattr__(self, "info", info)
        object.__setattr__(self, "refused", refused)
        object.__setattr__(self, "rebooted", rebooted)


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
