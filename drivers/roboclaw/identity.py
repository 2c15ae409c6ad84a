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

from typing import Final

from drivers.roboclaw.protocol import VERSION_MAX_LEN

__all__ = ["DEFAULT_EXPECTED_VERSION", "ERROR_IDENTITY", "VERSION_REPLY_MAX", "identity_mismatch"]

DEFAULT_EXPECTED_VERSION: Final = "roboclaw"  # every RoboClaw's version string names it ("USB Roboclaw 2x15a v4.2.8")
ERROR_IDENTITY: Final = 0x8000_0000  # the error code a motor reports for a wrong controller: no status bit uses it
VERSION_REPLY_MAX: Final = VERSION_MAX_LEN + 2  # the longest Read Version reply [bytes], CRC included


def identity_mismatch(version_text: str, expected: str) -> str | None:
    """Why `version_text` is not the expected controller, or None when `expected` is part of it."""
    if expected.casefold() in version_text.casefold():
        return None
    return f"expected a version containing {expected!r}"
