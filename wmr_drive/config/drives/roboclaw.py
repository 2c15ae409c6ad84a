"""`drives.<wheel>` with `type: roboclaw`: one motor channel of a Basicmicro RoboClaw (packet serial)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

import msgspec

from wmr_drive.config.base import Direction, DriveSection, GearRatio, doc


class RoboclawDriveConfig(DriveSection, frozen=True, tag="roboclaw", tag_field="type"):
    """One motor channel of a Basicmicro RoboClaw on a serial port (packet serial)."""

    port: Annotated[str, msgspec.Meta(min_length=1), doc("e.g. /dev/ttyACM0")]
    baudrate: Annotated[Literal[2400, 9600, 19200, 38400, 57600, 115200, 230400, 460800], doc(
        "serial baud rate, as set on the controller")] = 115200
    address: Annotated[int, msgspec.Meta(ge=0x80, le=0x87), doc(
        "the controller's packet-serial address (0x80-0x87)")] = 0x80
    channel: Annotated[Literal["M1", "M2"], doc("the motor channel that turns this wheel")] = "M1"
    counts_per_rev: Annotated[int, msgspec.Meta(ge=1, le=1 << 30), doc("encoder counts per motor turn")] = 4096
    gear_ratio: Annotated[GearRatio, doc("motor turns per wheel turn")] = 1.0
    direction: Annotated[Direction, doc("+1: positive motor turns drive the robot forward")] = 1
    serial_timeout_s: Annotated[float, msgspec.Meta(ge=0.1, le=25.5), doc("controller stops by itself")] = 0.5
    expect_version: Annotated[str, msgspec.Meta(max_length=48), doc(
        "checked after every (re)open, before anything moves: a part of the controller's Read Version "
        "(command 21) text, case-insensitive; '' accepts any controller answering at `address`")] = "Roboclaw"

    def check_pair(self, left: RoboclawDriveConfig, bus: Mapping[str, object]) -> None:
        """Two channels of one controller, or two controllers; the `bus` section is not used."""
        same_controller = self.port == left.port and self.address == left.address
        if same_controller and self.channel == left.channel:
            raise ValueError(f"drives.left.channel: must differ from drives.right.channel ({self.channel}) "
                             "on the same controller")
        if self.port == left.port and self.baudrate != left.baudrate:
            raise ValueError("drives.left.baudrate: wheels on one serial port must use one baud rate")
