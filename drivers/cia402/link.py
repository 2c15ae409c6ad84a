"""What the CiA 402 drives of one CAN port share: the daemon's heartbeat and SYNC, once per cycle.

The port's end-of-cycle hook runs each drive's own end-of-cycle work (SDO retries), then sends
the daemon's heartbeat (every 50 ms) and SYNC, once per cycle for all drives of the port: both
stop when the loop stalls, so the drives' consumer-heartbeat monitoring and their missing SYNC
see a hung daemon. TPDOs answering a SYNC are taken in by the next `poll`.
"""

from __future__ import annotations

from typing import Final, Protocol

from drivers.can_port import CanPort
from drivers.cia402.frames import encode_heartbeat, encode_sync

__all__ = ["MASTER_HEARTBEAT_PERIOD_S", "Cia402Link", "CycleMember", "link_for"]

MASTER_HEARTBEAT_PERIOD_S: Final = 0.05


class CycleMember(Protocol):
    """A drive on the link: told about the end of each cycle before the SYNC goes out."""

    def on_end_cycle(self, now_s: float) -> None: ...


class Cia402Link:
    """The daemon's heartbeat producer and SYNC producer on one port."""

    def __init__(self, port: CanPort, master_node_id: int) -> None:
        self.port = port
        self.master_node_id = master_node_id
        self.drives: list[CycleMember] = []
        self.next_heartbeat_s: float | None = None
        self.syncs = 0
        port.add_cycle_hook(self.end_cycle)

    def end_cycle(self, now_s: float) -> None:
        """Each drive's end-of-cycle work, the heartbeat when due, then SYNC."""
        for drive in self.drives:
            drive.on_end_cycle(now_s)
        if self.next_heartbeat_s is None or now_s >= self.next_heartbeat_s - 1e-9:
            self.next_heartbeat_s = now_s + MASTER_HEARTBEAT_PERIOD_S
            self.port.send(encode_heartbeat(self.master_node_id))
        # Last, after every RPDO of this cycle: the drives sample and answer with their TPDOs.
        self.port.send(encode_sync())
        self.syncs += 1


_SHARED_KEY: Final = "cia402.link"


def link_for(port: CanPort, master_node_id: int) -> Cia402Link:
    """The link of `port` (made on first use); ValueError if its drives disagree on master_node_id."""
    link = port.shared.get(_SHARED_KEY)
    if not isinstance(link, Cia402Link):
        link = Cia402Link(port, master_node_id)
        port.shared[_SHARED_KEY] = link
    elif link.master_node_id != master_node_id:
        raise ValueError(f"the drives of one port must share master_node_id ({link.master_node_id})")
    return link
