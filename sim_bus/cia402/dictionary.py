"""canopen's slave side without a bus or threads, and typed reads of the drive's object dictionary.

canopen does the object dictionary (from the EDS), the SDO server, the NMT slave states, the
PDO maps and the EMCY encoding. `CaptureNetwork` replaces its networking: every frame sent goes
to an outbox the drive empties, and no periodic sender thread is started, so the emulated
drive runs only when the simulator calls it and fault injection sees every frame.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import Final, cast

import canopen
from canopen.network import PeriodicMessageTask
from canopen.nmt import NMT_STATES
from canopen.objectdictionary import ODVariable
from canopen.sdo.exceptions import SdoAbortedError

from sim_bus.cia402.constants import NMT_INITIALISING

NMT_CODES: Final[dict[str, int]] = {name: code for code, name in NMT_STATES.items()}

# canopen logs every SDO transfer and PDO map entry of the emulated drives at INFO: quiet those
# loggers (unless a level was chosen for them) so that a daemon log at INFO stays readable.
_CHATTY_LOGGERS = ("canopen.sdo.server", "canopen.pdo.base", "canopen.nmt")


def quiet_canopen() -> None:
    for name in _CHATTY_LOGGERS:
        logger = logging.getLogger(name)
        if logger.level == logging.NOTSET:
            logger.setLevel(logging.WARNING)


class _InertTask:
    """What canopen's NmtSlave gets instead of a periodic sender thread (heartbeats are ours)."""

    def stop(self) -> None:
        pass

    def update(self, data: object) -> None:
        pass


class CaptureNetwork(canopen.Network):
    """A canopen Network without a bus: frames sent go to an outbox, nothing runs on a thread."""

    def __init__(self) -> None:
        super().__init__(None)
        self.outbox: list[tuple[int, bytes]] = []

    def send_message(self, can_id: int, data: Iterable[int], remote: bool = False) -> None:
        self.outbox.append((can_id, bytes(data)))

    # canopen hands over bytes, bytearrays or lists of ints (its heartbeat): typed as loosely,
    # since the compiled build (`make fast`) checks argument types at run time.
    def send_periodic(self, can_id: int, data: object, period: float, remote: bool = False) -> PeriodicMessageTask:
        return cast(PeriodicMessageTask, _InertTask())


def nmt_code(node: canopen.LocalNode) -> int:
    """The node's NMT state: 0 initialising, 4 stopped, 5 operational, 127 pre-operational."""
    return NMT_CODES.get(node.nmt.state, NMT_INITIALISING)


def od_variable(node: canopen.LocalNode, index: int, subindex: int) -> ODVariable:
    """The dictionary entry index:subindex (KeyError if absent)."""
    obj = node.object_dictionary[index]
    var = obj if isinstance(obj, ODVariable) else obj[subindex]
    assert isinstance(var, ODVariable)
    return var


def stored_int(node: canopen.LocalNode, index: int, subindex: int) -> int:
    """The value stored at index:subindex (or its EDS default), decoded as an integer."""
    var = od_variable(node, index, subindex)
    value = var.decode_raw(node.get_data(index, subindex))
    return int(cast(int, value))


def stored_u32(node: canopen.LocalNode, index: int, subindex: int) -> int:
    return stored_int(node, index, subindex) & 0xFFFF_FFFF


def od_int(node: canopen.LocalNode, index: int, fallback: int = 0) -> int:
    """stored_int(index, 0), or fallback when the dictionary has no such object or it cannot be read."""
    try:
        return stored_int(node, index, 0)
    except (KeyError, SdoAbortedError):
        return fallback
