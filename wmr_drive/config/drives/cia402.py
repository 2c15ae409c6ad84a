"""`drives.<wheel>` with `type: cia402`: a CANopen CiA 402 drive."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

import msgspec

from wmr_drive.config.base import Direction, DriveSection, GearRatio, doc
from wmr_drive.config.drives.can import check_can_pair


class Cia402DriveConfig(DriveSection, frozen=True, tag="cia402", tag_field="type"):
    """A CANopen CiA 402 drive (Maxon, Nanotec, Copley, Elmo, ...)."""

    node_id: Annotated[int, msgspec.Meta(ge=1, le=127), doc("the drive's CANopen node id")]
    eds: Annotated[str | None, doc(
        "the vendor's EDS/DCF; default: the generic CiA 402 EDS shipped with wmr-drive")] = None
    mode: Annotated[Literal["csv", "pv"], doc(
        "cyclic synchronous velocity (SYNC each cycle) or profile velocity")] = "csv"
    counts_per_rev: Annotated[int, msgspec.Meta(ge=1, le=1 << 30), doc("0x6064 units per motor turn")] = 4096
    gear_ratio: Annotated[GearRatio, doc("motor turns per wheel turn")] = 1.0
    direction: Annotated[Direction, doc("+1: positive motor turns drive the robot forward")] = 1
    heartbeat_ms: Annotated[int, msgspec.Meta(ge=10, le=10000), doc("the drive's producer heartbeat")] = 100

    def check_pair(self, left: Cia402DriveConfig, bus: Mapping[str, object]) -> None:
        check_can_pair(self.node_id, left.node_id, bus)
