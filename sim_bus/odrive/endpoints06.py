"""The endpoint table of the emulated ODrive 0.6 build, and its flat_endpoints.json.

A real build exports flat_endpoints.json (path -> id and type); ids move between builds. The
emulator keeps a handful of endpoints and derives their ids from the firmware version, so a
file written for another version does not fit, as with real drives. `flat_endpoints_document`
is that build's file, for tests and users of the simulator.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, Final

from sim_bus.odrive.protocol06 import PRODUCT_LINES

FORMATS: Final[dict[str, str]] = {"bool": "?", "uint8": "B", "uint32": "I", "float": "f"}

ENABLE_WATCHDOG: Final = "axis0.config.enable_watchdog"
WATCHDOG_TIMEOUT: Final = "axis0.config.watchdog_timeout"
VEL_LIMIT: Final = "axis0.controller.config.vel_limit"
NODE_ID: Final = "axis0.config.can.node_id"
HEARTBEAT_RATE: Final = "axis0.config.can.heartbeat_msg_rate_ms"
VBUS_VOLTAGE: Final = "vbus_voltage"

# (path, type, writable here)
_TABLE: Final = (
    (VBUS_VOLTAGE, "float", False),
    (NODE_ID, "uint8", False),
    (HEARTBEAT_RATE, "uint32", False),
    (ENABLE_WATCHDOG, "bool", True),
    (WATCHDOG_TIMEOUT, "float", True),
    (VEL_LIMIT, "float", True),
)


@dataclass(frozen=True, slots=True)
class SimEndpoint:
    path: str
    id: int
    type: str
    writable: bool

    def pack(self, value: float | bool) -> bytes:
        return struct.pack("<" + FORMATS[self.type], value)

    def unpack(self, data: bytes) -> float | bool | None:
        """The value written in `data`, or None when it is too short for this type."""
        fmt = "<" + FORMATS[self.type]
        if len(data) < struct.calcsize(fmt):
            return None
        (value,) = struct.unpack_from(fmt, data)
        return value  # type: ignore[no-any-return]


def endpoints_for(fw_version: tuple[int, int, int]) -> dict[int, SimEndpoint]:
    """The emulated build's endpoints by id (ids depend on the firmware version)."""
    base = 100 + 256 * fw_version[1] + 8 * fw_version[2]  # 8 >= the table: no id shared between revisions
    return {base + i: SimEndpoint(path, base + i, kind, writable) for i, (path, kind, writable) in enumerate(_TABLE)}


def flat_endpoints_document(product: str, fw_version: tuple[int, int, int]) -> dict[str, Any]:
    """flat_endpoints.json of the emulated `product` ("pro", "s1", "micro") at `fw_version`."""
    hw = PRODUCT_LINES[product]
    return {
        "fw_version": ".".join(str(v) for v in fw_version),
        "hw_version": ".".join(str(v) for v in hw),
        "endpoints": {ep.path: {"id": ep.id, "type": ep.type, "access": "rw" if ep.writable else "r"}
                      for ep in endpoints_for(fw_version).values()},
    }
