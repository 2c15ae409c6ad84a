"""`drives.<wheel>` with `type: odrive`: an ODrive axis speaking CANSimple (firmware 0.5.x or 0.6.x)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

import msgspec

from wmr_drive.config.base import Direction, DriveSection, GearRatio, doc
from wmr_drive.config.drives.can import check_can_pair

OdriveFirmware = Literal["0.5", "0.6"]


class OdriveDriveConfig(DriveSection, frozen=True, tag="odrive", tag_field="type"):
    node_id: Annotated[int, msgspec.Meta(ge=0, le=63), doc(
        "the axis' CANSimple node id (arbitration id = node_id << 5 | cmd_id)")]
    gear_ratio: Annotated[GearRatio, doc("motor turns per wheel turn")] = 1.0
    direction: Annotated[Direction, doc("+1: positive motor turns drive the robot forward")] = 1
    firmware: Annotated[OdriveFirmware | Literal["auto"], doc(
        "'0.5' (ODrive v3.x), '0.6' (Pro, S1, Micro), or 'auto': detected while arming (Get_Version + "
        "heartbeat)")] = "auto"
    version_request: Annotated[Literal["rtr", "empty"], doc(
        "get_Version/Get_Error requests: RTR, or an empty frame")] = "rtr"
    current_limit_a: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0), doc("sent with Set_Limits at arming")] = 10.0
    watchdog_timeout_s: Annotated[Annotated[float, msgspec.Meta(ge=0.02, le=60.0)] | None, doc(
        "0.6 only: enable the drive's own CAN watchdog with this timeout [s] at arming, through the endpoint "
        "ids of the drive's flat_endpoints.json (of its firmware and hardware version)")] = None
    flat_endpoints: Annotated[str | None, doc(
        "path of the drive's flat_endpoints.json (0.6: endpoint ids for the watchdog setup)")] = None

    def check_pair(self, left: OdriveDriveConfig, bus: Mapping[str, object]) -> None:
        check_can_pair(self.node_id, left.node_id, bus)
        for wheel, d in (("right", self), ("left", left)):
            d.check_watchdog(wheel)

    def check_watchdog(self, wheel: str) -> None:
        """watchdog_timeout_s needs a 0.6 drive (or auto) and its flat_endpoints.json."""
        if self.watchdog_timeout_s is None:
            return
        key = f"drives.{wheel}.watchdog_timeout_s"
        if self.firmware == "0.5":
            raise ValueError(f"{key}: needs firmware \"0.6\" or \"auto\" (0.5 has no endpoint access over CAN; "
                             "set its watchdog with odrivetool)")
        if self.flat_endpoints is None:
            raise ValueError(f"{key}: needs drives.{wheel}.flat_endpoints, the drive's flat_endpoints.json")
