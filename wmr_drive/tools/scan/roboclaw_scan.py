"""The scan's serial edge: RoboClaw Read Version (command 21) at addresses 0x80-0x87 (I/O).

Read Version is a read: it changes nothing on the controller. The reply is text ending in a line
feed and a NUL, then the CRC16 over address, command and text (the drivers' own decoder checks it).
Each address gets one request with a short timeout; at each baud rate tried in turn, until one
answers (a controller answers only at the baud rate set on it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

from drivers.roboclaw.identity import VERSION_REPLY_MAX, version_request
from drivers.roboclaw.protocol import BadReply, decode_version, version_reply_complete, wire_time_s
from drivers.roboclaw.transport import PortLost, SerialTransport
from wmr_drive.tools.scan.report import RoboclawFound

ADDRESSES: Final = range(0x80, 0x88)
DEFAULT_BAUDRATES: Final = (115200, 38400, 460800, 9600)
_SLACK_S: Final = 0.03  # the controller's own reply latency on top of the wire time [s]


class ScanPortError(Exception):
    """The serial port cannot be opened (exit 3), naming it."""


def scan_roboclaw(port: str, baudrates: Sequence[int] = DEFAULT_BAUDRATES) -> tuple[list[RoboclawFound], int | None]:
    """(the controllers that answered on `port`, the baud rate they answered at, or None)."""
    for baudrate in baudrates:
        try:
            transport = SerialTransport(port, baudrate)
        except (OSError, ValueError) as exc:  # pyserial's SerialException is an OSError
            raise ScanPortError(f"--serial {port}: cannot open the port: {exc}") from None
        try:
            found = _read_versions(transport, port, baudrate)
        finally:
            transport.close()
        if found:
            return found, baudrate
    return [], None


def _read_versions(transport: SerialTransport, port: str, baudrate: int) -> list[RoboclawFound]:
    timeout_s = wire_time_s(4 + VERSION_REPLY_MAX, baudrate) + _SLACK_S
    found = []
    for address in ADDRESSES:
        try:
            reply = transport.exchange(version_request(address), VERSION_REPLY_MAX, timeout_s,
                                       complete=version_reply_complete)
        except PortLost as exc:
            raise ScanPortError(f"--serial {port}: {exc}") from None
        try:
            found.append(RoboclawFound(port, address, decode_version(address, reply)))
        except BadReply:
            continue  # nothing at this address (or noise): not a RoboClaw answering
    return found
