"""The `drives.<wheel>` schemas, one module per drive type: odrive.py, cia402.py, roboclaw.py.

Each is a tagged msgspec struct (`DriveSection`, `tag="<type>", tag_field="type"`); `DRIVE_SCHEMAS`
lists them, and `wmr_drive.config` decodes `drives.right`/`drives.left` as their union. They import
msgspec and `wmr_drive.config.base` only (the CAN types also can.py), never a backend: the backends
(wmr_drive/backends/registry.py) map each schema's tag to its backend class.
"""

from __future__ import annotations

from wmr_drive.config.base import DriveSection
from wmr_drive.config.drives.cia402 import Cia402DriveConfig
from wmr_drive.config.drives.odrive import OdriveDriveConfig
from wmr_drive.config.drives.roboclaw import RoboclawDriveConfig

__all__ = ["DRIVE_SCHEMAS", "Cia402DriveConfig", "OdriveDriveConfig", "RoboclawDriveConfig"]

# Every drive type's schema, in documentation order; the first one is the default of `drives`.
DRIVE_SCHEMAS: tuple[type[DriveSection], ...] = (OdriveDriveConfig, Cia402DriveConfig, RoboclawDriveConfig)
