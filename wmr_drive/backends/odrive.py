"""ODrive backend (CANSimple over python-can): the shared CAN bus and port, one OdriveAxis per wheel."""

from __future__ import annotations

from typing import TYPE_CHECKING

from drivers.base import WheelDrive
from drivers.can_port import CanPort
from drivers.odrive import OdriveAxis
from wmr_drive.backends.base import own_drives, sim_of
from wmr_drive.backends.can_family import CanBackend
from wmr_drive.config import Config
from wmr_drive.config.base import ConfigError, WheelName
from wmr_drive.config.drives.odrive import OdriveDriveConfig
from wmr_drive.config.sim import WheelTruth

if TYPE_CHECKING:
    from sim_bus.odrive import AxisMount


class OdriveBackend(CanBackend):
    """`type: odrive` drives; the simulator emulates ODrive axes on the same CAN frames."""

    def __init__(self, cfg: Config) -> None:
        super().__init__(cfg)
        self._drives = own_drives(cfg, OdriveDriveConfig)

    def _open_drive(self, wheel: WheelName, port: CanPort) -> WheelDrive:
        d = self._drives[wheel]
        try:
            return OdriveAxis(wheel, port, d.node_id, gear_ratio=d.gear_ratio, direction=d.direction,
                              firmware=d.firmware, version_request=d.version_request,
                              wheel_speed_limit_rad_s=self._cfg.limits.wheel_speed_rad_s,
                              current_limit_a=d.current_limit_a, watchdog_timeout_s=d.watchdog_timeout_s,
                              flat_endpoints=d.flat_endpoints)
        except ValueError as exc:  # e.g. an unreadable flat_endpoints.json
            raise ConfigError(f"drives.{wheel}: {exc}") from None

    def _sim_mount(self, truth: WheelTruth) -> AxisMount:
        """The emulated axis turning a wheel: the firmware `sim.odrive_firmware` gives the drive
        (0.5, or 0.6 with the product and version of `sim`), the true node id, gear and direction."""
        from sim_bus.odrive import AxisMount
        from sim_bus.odrive.axis06 import Odrive06Mount

        sim = sim_of(self._cfg)
        chosen = sim.odrive_firmware
        firmware = chosen if isinstance(chosen, str) else chosen.get(truth.drive, "0.5")
        node_id = int(truth.key[0])
        if firmware == "0.6":
            return Odrive06Mount(node_id=node_id, gear_ratio=truth.gear_ratio, direction=truth.direction,
                                 product=sim.odrive_product, fw_version=sim.odrive_fw_version)
        return AxisMount(node_id=node_id, gear_ratio=truth.gear_ratio, direction=truth.direction)
