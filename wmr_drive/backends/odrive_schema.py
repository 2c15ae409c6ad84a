"""`drives.<wheel>` with `type: odrive`: an ODrive axis speaking CANSimple."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated

import msgspec

from wmr_drive.backends.can_schema import check_can_pair
from wmr_drive.config_base import Direction, DriveSection, GearRatio


class OdriveDriveConfig(DriveSection, frozen=True, tag="odrive", tag_field="type"):
    node_id: Annotated[int, msgspec.Meta(ge=0, le=63)]
    gear_ratio: GearRatio = 1.0  # motor turns per wheel turn
    direction: Direction = 1  # +1: positive motor turns drive the robot forward

    def check_pair(self, left: OdriveDriveConfig, bus: Mapping[str, object]) -> None:
        check_can_pair(self.node_id, left.node_id, bus)
