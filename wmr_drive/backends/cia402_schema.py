"""`drives.<wheel>` with `type: cia402`: a CANopen CiA 402 drive."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

import msgspec

from wmr_drive.backends.can_schema import check_can_pair
from wmr_drive.config_base import Direction, DriveSection, GearRatio


class Cia402DriveConfig(DriveSection, frozen=True, tag="cia402", tag_field="type"):
    """A CANopen CiA 402 drive (Maxon, Nanotec, Copley, Elmo, ...)."""

    node_id: Annotated[int, msgspec.Meta(ge=1, le=127)]
    eds: str | None = None  # the vendor's EDS/DCF; default: the generic CiA 402 EDS shipped with wmr-drive
    mode: Literal["csv", "pv"] = "csv"  # cyclic synchronous velocity (SYNC each cycle) or profile velocity
    counts_per_rev: Annotated[int, msgspec.Meta(ge=1, le=1 << 30)] = 4096  # 0x6064 units per motor turn
    gear_ratio: GearRatio = 1.0  # motor turns per wheel turn
    direction: Direction = 1
    heartbeat_ms: Annotated[int, msgspec.Meta(ge=10, le=10000)] = 100  # the drive's producer heartbeat

    def check_pair(self, left: Cia402DriveConfig, bus: Mapping[str, object]) -> None:
        check_can_pair(self.node_id, left.node_id, bus)
