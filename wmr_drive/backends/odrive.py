"""ODrive backend (CANSimple over python-can): the shared CAN bus and port, one OdriveAxis per wheel."""

from __future__ import annotations

from typing import TYPE_CHECKING

from drivers.base import WheelDrive
from drivers.can_port import CanPort
from drivers.odrive import OdriveAxis
from wmr_drive.backends.base import own_drives
from wmr_drive.backends.can_family import CanBackend
from wmr_drive.backends.odrive_schema import OdriveDriveConfig
from wmr_drive.config import Config
from wmr_drive.config_base import WheelName

if TYPE_CHECKING:
    from sim_bus.odrive import AxisMount


class OdriveBackend(CanBackend):
    """`type: odrive` drives; the simulator emulates ODrive axes on the same CAN frames."""

    def __init__(self, cfg: Config) -> None:
        super().__init__(cfg)
        self._drives = own_drives(cfg, OdriveDriveConfig)

    def _open_drive(self, wheel: WheelName, port: CanPort) -> WheelDrive:
        d = self._drives[wheel]
        return OdriveAxis(wheel, port, d.node_id, gear_ratio=d.gear_ratio, direction=d.direction)

    def _sim_mount(self, wheel: WheelName) -> AxisMount:
        from sim_bus.odrive import AxisMount

        d = self._drives[wheel]
        return AxisMount(node_id=d.node_id, gear_ratio=d.gear_ratio, direction=d.direction)
