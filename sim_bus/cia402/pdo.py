"""The emulated drive's PDOs: which maps are live, the CiA 301 mapping rules, TPDOs on SYNC.

The PDO configuration lives in the dictionary (0x1400.. / 0x1600.. RPDO communication and
mapping, 0x1800.. / 0x1A00.. TPDO); `PdoConfig.load` reads it with canopen's PdoMap.read through
the drive's own SDO server when the node starts (and again after a PDO is rewritten while
OPERATIONAL). TPDOs with transmission type 1..240 are sent on every n-th SYNC; event-driven
TPDOs (254/255) are not emulated.

Mapping rules of CiA 301, checked before a write is stored (an SdoAbortedError refuses it):
a mapping is changed only while its PDO is invalid (COB-id bit 31) and its count is 0; a count
that makes the PDO longer than 64 bits or maps an object that is not PDO-mappable is refused.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import canopen
from canopen.pdo import PdoMap
from canopen.sdo.exceptions import SdoAbortedError

from sim_bus.cia402.constants import (
    ABORT_PDO_CANNOT_MAP,
    ABORT_PDO_LENGTH_EXCEEDED,
    ABORT_UNSUPPORTED_ACCESS,
    OD_POSITION_ACTUAL,
    OD_VELOCITY_ACTUAL,
    PDO_MAX_BITS,
    PDO_NOT_VALID,
)
from sim_bus.cia402.dictionary import od_variable, stored_int, stored_u32

_FEEDBACK_OBJECTS = (OD_POSITION_ACTUAL, OD_VELOCITY_ACTUAL)


def is_pdo_comm(index: int) -> bool:
    """A PDO communication parameter (RPDO 0x1400.., TPDO 0x1800..)."""
    return 0x1400 <= index <= 0x15FF or 0x1800 <= index <= 0x19FF


def is_pdo_mapping(index: int) -> bool:
    """A PDO mapping parameter (RPDO 0x1600.., TPDO 0x1A00..)."""
    return 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF


def check_mapping_write(node: canopen.LocalNode, index: int, subindex: int, data: bytes | bytearray) -> None:
    """Refuse (SdoAbortedError) a write to mapping parameter index:subindex that CiA 301 forbids."""
    comm = index - 0x200  # 0x1600 -> 0x1400, 0x1A00 -> 0x1800
    if not stored_u32(node, comm, 1) & PDO_NOT_VALID:
        raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)  # map only while the PDO is invalid
    count = stored_int(node, index, 0)
    if subindex >= 1:
        if count != 0:
            raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)  # count first set to 0
        return
    new_count = int.from_bytes(data, "little")
    bits = 0
    for k in range(1, new_count + 1):
        entry = stored_int(node, index, k)
        try:
            obj = od_variable(node, entry >> 16, (entry >> 8) & 0xFF)
        except KeyError:
            raise SdoAbortedError(ABORT_PDO_CANNOT_MAP) from None
        if not obj.pdo_mappable:
            raise SdoAbortedError(ABORT_PDO_CANNOT_MAP)
        bits += entry & 0xFF
    if bits > PDO_MAX_BITS:
        raise SdoAbortedError(ABORT_PDO_LENGTH_EXCEEDED)


class PdoConfig:
    """The PDO maps in force (none until the node is OPERATIONAL)."""

    def __init__(self, node: canopen.LocalNode, on_rpdo: Callable[[PdoMap], None]) -> None:
        self._node = node
        self._on_rpdo = on_rpdo
        self.rpdo_ids: set[int] = set()
        self.tpdos: list[PdoMap] = []
        self.feedback_ids: set[int] = set()  # TPDOs that carry position or velocity
        self.reload_pending = False  # a PDO was rewritten while OPERATIONAL

    def clear(self) -> None:
        """No PDO in force (the node left OPERATIONAL or was reset)."""
        self.rpdo_ids = set()
        self.tpdos = []
        self.feedback_ids = set()

    def load(self) -> None:
        """Read the PDO configuration from the dictionary (canopen's PdoMap.read via the local SDO server)."""
        self.reload_pending = False
        rpdo: Any = self._node.rpdo
        tpdo: Any = self._node.tpdo
        rpdo.read()
        tpdo.read()
        self.rpdo_ids = set()
        for pdo_map in rpdo.map.values():
            if pdo_map.enabled and pdo_map.cob_id is not None:
                self.rpdo_ids.add(pdo_map.cob_id)
                if self._on_rpdo not in pdo_map.callbacks:
                    pdo_map.add_callback(self._on_rpdo)
        self.tpdos = [m for m in tpdo.map.values() if m.enabled and m.cob_id is not None]
        self.feedback_ids = {
            m.cob_id for m in self.tpdos
            if m.cob_id is not None and any(v.index in _FEEDBACK_OBJECTS for v in m.map)
        }

    def note_comm_write(self, subindex: int, operational: bool) -> None:
        """A communication parameter is being written: a new COB-id while OPERATIONAL reloads the maps."""
        if subindex == 1 and operational:
            self.reload_pending = True

    def transmit_on_sync(self, sync_count: int) -> int:
        """Send the TPDOs due at SYNC number sync_count, with the values now; return how many."""
        sent = 0
        node = self._node
        for tpdo in self.tpdos:
            n = tpdo.trans_type or 0
            if 1 <= n <= 240 and sync_count % n == 0:
                for var in tpdo.map:
                    var.set_data(node.get_data(var.index, var.subindex))
                tpdo.transmit()
                sent += 1
        return sent
