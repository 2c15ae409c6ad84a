"""Notices CANopen traffic on a CAN port, so that node 0 is never probed on id 0x000 (CANopen NMT).

ODrive node 0's Get_Version request has arbitration id 0x000, which CANopen devices take as a
(malformed) NMT command. `CanopenWatch` looks at the frames no ODrive axis claims and remembers
the first that can only be CANopen:
- an NMT command: id 0x000 with 2 bytes (command specifier 0x01, 0x02, 0x80, 0x81 or 0x82);
- a heartbeat or boot-up: id 0x701..0x77F with 1 byte holding an NMT state (0x00, 0x04,
  0x05, 0x7F). (CANsimple frames of nodes 56..59 use these ids too, with other lengths.)
A CANopen bus whose devices send neither within the listening window goes unnoticed: set
the firmware by hand on such a bus.
"""

from __future__ import annotations

from typing import Final

import can

from drivers.can_port import CanPort

__all__ = ["CanopenWatch", "canopen_frame", "watch_for"]

_NMT_COMMANDS: Final = frozenset({0x01, 0x02, 0x80, 0x81, 0x82})
_NMT_STATES: Final = frozenset({0x00, 0x04, 0x05, 0x7F})


def canopen_frame(can_id: int, data: bytes | bytearray) -> str | None:
    """What CANopen frame this is ("NMT command 0x01 on 0x000", "heartbeat of node 5 on 0x705"), or None."""
    if can_id == 0x000 and len(data) == 2 and data[0] in _NMT_COMMANDS:
        return f"NMT command 0x{data[0]:02X} on 0x000"
    if 0x701 <= can_id <= 0x77F and len(data) == 1 and data[0] in _NMT_STATES:
        return f"heartbeat of CANopen node {can_id - 0x700} on 0x{can_id:03X}"
    return None


class CanopenWatch:
    """The first CANopen frame seen on one port (`seen`), or None."""

    def __init__(self, port: CanPort) -> None:
        self.seen: str | None = None
        port.observe_unclaimed(self.on_frame)

    def on_frame(self, msg: can.Message, now_s: float) -> None:
        """Look at one frame (unclaimed, or one an axis handed on: e.g. a 2-byte frame on 0x000)."""
        if self.seen is None:
            self.seen = canopen_frame(msg.arbitration_id, msg.data)


_SHARED_KEY: Final = "odrive.canopen_watch"


def watch_for(port: CanPort) -> CanopenWatch:
    """The watch of `port`, made on first use (one per port, shared by its axes)."""
    watch = port.shared.get(_SHARED_KEY)
    if not isinstance(watch, CanopenWatch):
        watch = CanopenWatch(port)
        port.shared[_SHARED_KEY] = watch
    return watch
