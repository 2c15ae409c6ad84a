"""Which controller answers: after every (re)open of the port, before anything moves.

A serial path can name another device after a re-plug (ttyACM0 and ttyACM1 swapped, a GPS on
the robot's old port), and a controller at another address may share the line. So after each
open the port reads Read Version (21) from every configured address: a reply with a valid CRC
proves that address answers (the CRC covers the address), and its text must contain the
expected part (case-insensitive; "" accepts any controller that answers). Until then the port
sends that controller no command and no bring-up; a mismatch is a definitive refusal
(`ERROR_IDENTITY`, reported by its motors with `DriveStatus.refused`) until the next request
to arm or the next re-open.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Final

from drivers.roboclaw.controller import Controller
from drivers.roboclaw.protocol import CMD_READ_VERSION, VERSION_MAX_LEN, read_request

__all__ = ["DEFAULT_EXPECTED_VERSION", "ERROR_IDENTITY", "VERSION_REPLY_MAX", "identify", "identity_mismatch",
           "version_request"]

_LOG = logging.getLogger("drivers.roboclaw.port")

DEFAULT_EXPECTED_VERSION: Final = "roboclaw"  # every RoboClaw's version string names it ("USB Roboclaw 2x15a v4.2.8")
ERROR_IDENTITY: Final = 0x8000_0000  # the error code a motor reports for a wrong controller: no status bit uses it
VERSION_REPLY_MAX: Final = VERSION_MAX_LEN + 2  # the longest Read Version reply [bytes], CRC included


def version_request(address: int) -> bytes:
    """The Read Version request to `address`."""
    return read_request(address, CMD_READ_VERSION)


def identity_mismatch(version_text: str, expected: str) -> str | None:
    """Why `version_text` is not the expected controller, or None when `expected` is part of it."""
    if expected.casefold() in version_text.casefold():
        return None
    return f"expected a version containing {expected!r}"


def identify(ctl: Controller, read_version: Callable[[], str | None], lock: threading.Lock,
             port_name: str) -> bool | None:
    """Identify `ctl` unless it was identified (or refused) since the latest open: on the exchange side.

    read_version() does the Read Version transaction (None: no usable reply). The outcome is
    stored under `lock` (ctl.version, or ctl.identity_error naming the port, the address and
    what answered). Returns None when nothing was read, True for a match, False for a mismatch.
    """
    with lock:
        if ctl.version is not None or ctl.identity_error is not None:
            return None
    text = read_version()
    if text is None:
        return None
    mismatch = identity_mismatch(text, ctl.expected_version)
    why = f"{port_name}: address 0x{ctl.address:02X} answers {text!r}, {mismatch}"
    with lock:
        ctl.version, ctl.identity_error = (text, None) if mismatch is None else (None, why)
    _LOG.log(logging.INFO if mismatch is None else logging.ERROR, "%s: address 0x%02X: %r%s", port_name, ctl.address,
             text, "" if mismatch is None else f", {mismatch}")
    return mismatch is None
