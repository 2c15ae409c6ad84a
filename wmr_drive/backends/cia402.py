"""CiA 402 backend (CANopen over python-can and canopen): the shared CAN bus and port, one Cia402Drive per wheel."""

from __future__ import annotations

from typing import TYPE_CHECKING

from drivers.base import DriveError, WheelDrive
from drivers.can_port import CanPort
from drivers.cia402 import DEFAULT_EDS_PATH, Cia402Drive
from wmr_drive.backends.base import own_drives
from wmr_drive.backends.can_family import CanBackend
from wmr_drive.config import Config, ConfigError
from wmr_drive.config.base import WheelName
from wmr_drive.config.drives.cia402 import Cia402DriveConfig
from wmr_drive.config.sim import WheelTruth

if TYPE_CHECKING:
    from sim_bus.cia402 import Cia402Mount


class Cia402Backend(CanBackend):
    """`type: cia402` drives; the simulator emulates CiA 402 drives from the same EDS."""

    def __init__(self, cfg: Config) -> None:
        super().__init__(cfg)
        self._drives = own_drives(cfg, Cia402DriveConfig)

    def _open_drive(self, wheel: WheelName, port: CanPort) -> WheelDrive:
        d = self._drives[wheel]
        try:
            return Cia402Drive(wheel, port, d.node_id, eds=d.eds, mode=d.mode, counts_per_rev=d.counts_per_rev,
                               gear_ratio=d.gear_ratio, direction=d.direction, heartbeat_ms=d.heartbeat_ms)
        except (DriveError, ValueError) as exc:
            raise ConfigError(f"drives.{wheel}: {exc}") from None

    def _sim_mount(self, truth: WheelTruth) -> Cia402Mount:
        """The emulated drive turning a wheel: the device of drives.<truth.drive> (its EDS and counts
        per motor turn) on the true node id, with the true gear and direction."""
        from sim_bus.cia402 import Cia402Mount

        d = self._drives[truth.drive]
        return Cia402Mount(node_id=int(truth.key[0]), eds_path=str(d.eds or DEFAULT_EDS_PATH),
                           gear_ratio=truth.gear_ratio, direction=truth.direction, counts_per_rev=d.counts_per_rev)
