"""`drives.<wheel>` with `type: odrive`: an ODrive axis speaking CANSimple (firmware 0.5.x or 0.6.x)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

import msgspec

from wmr_drive.backends.can_schema import check_can_pair
from wmr_drive.config_base import Direction, DriveSection, GearRatio

OdriveFirmware = Literal["0.5", "0.6"]


class OdriveDriveConfig(DriveSection, frozen=True, tag="odrive", tag_field="type"):
    node_id: Annotated[int, msgspec.Meta(ge=0, le=63)]
    gear_ratio: GearRatio = 1.0  # motor turns per wheel turn
    direction: Direction = 1  # +1: positive motor turns drive the robot forward
    # "0.5" (ODrive v3.x), "0.6" (Pro, S1, Micro), or "auto": detected while arming (Get_Version + heartbeat)
    firmware: OdriveFirmware | Literal["auto"] = "auto"
    version_request: Literal["rtr", "empty"] = "rtr"  # Get_Version/Get_Error requests: RTR, or an empty frame
    current_limit_a: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = 10.0  # sent with Set_Limits at arming
    # 0.6 only: enable the drive's own CAN watchdog with this timeout [s] at arming, through the
    # endpoint ids of the drive's flat_endpoints.json (of its firmware and hardware version)
    watchdog_timeout_s: Annotated[float, msgspec.Meta(ge=0.02, le=60.0)] | None = None
    flat_endpoints: str | None = None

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
