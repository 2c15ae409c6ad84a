"""What a passive listen on a CAN bus heard, classified (pure: frames in, no bus, no clock).

ODrive CANSimple ids are node << 5 | cmd and CANopen COB-IDs function << 7 | node, on the same
11 bits, so an id alone does not say who sent it (ODrive node 4's 0x081 and 0x089 sit in the
CANopen EMCY range). The order of evidence:
1. ODrive axes first: a node with an 8-byte heartbeat (cmd 0x01) of a known layout (0.5 or 0.6)
   and 8-byte encoder estimates (cmd 0x09). Every id of such a node is then the ODrive's.
2. CANopen only from what cannot be an ODrive's: a 1-byte heartbeat / boot-up on 0x701-0x77F
   holding an NMT state. EMCY-looking frames (0x081-0x0FF, 8 bytes) are counted per node but
   never make a CANopen node by themselves; an SDO answer does (the active sweep, `plan`).
3. Anything else is counted per id ("unknown").
The heartbeat layout check is the drivers' own (`drivers.odrive.detect.heartbeat_layout`), passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final

ODRIVE_HEARTBEAT: Final = 0x01
ODRIVE_ENCODER: Final = 0x09
NMT_STATE_NAMES: Final[dict[int, str]] = {0x00: "BOOTUP", 0x04: "STOPPED", 0x05: "OPERATIONAL",
                                          0x7F: "PRE-OPERATIONAL"}
KNOWN_LAYOUTS: Final = ("0.5", "0.6")

LayoutFn = Callable[[bytes], str]
"""heartbeat payload -> "0.5", "0.6" or "neither" (drivers.odrive.detect.heartbeat_layout)."""
CanopenFrameFn = Callable[[int, bytes], "str | None"]
"""(id, payload) -> what CANopen-only frame it is, or None (drivers.odrive.bus_watch.canopen_frame)."""


@dataclass
class OdriveHeard:
    """One ODrive node as heard: its last heartbeat and how many of each cyclic frame."""

    node_id: int
    heartbeat: bytes = b""
    layout: str = "neither"
    heartbeats: int = 0
    encoder_frames: int = 0

    @property
    def confirmed(self) -> bool:
        return self.layout in KNOWN_LAYOUTS and self.heartbeats > 0 and self.encoder_frames > 0


@dataclass
class CanopenHeard:
    """One CANopen node as heard: its last NMT state from a heartbeat or boot-up, EMCY frames."""

    node_id: int
    nmt_state: str | None = None
    boot_ups: int = 0
    heartbeats: int = 0


@dataclass
class ListenResult:
    """The classification of everything heard."""

    odrives: dict[int, OdriveHeard] = field(default_factory=dict)
    canopen: dict[int, CanopenHeard] = field(default_factory=dict)
    emcy_candidates: dict[int, int] = field(default_factory=dict)  # node -> EMCY-looking frames (unconfirmed)
    emcy_last: dict[int, bytes] = field(default_factory=dict)  # node -> the last EMCY-looking payload
    unknown: dict[int, int] = field(default_factory=dict)  # can id -> frames nobody claims
    frames: int = 0
    first_canopen: str | None = None  # the first frame no ODrive claims that only CANopen sends

    def canopen_seen(self) -> str | None:
        """The first CANopen-only traffic heard (an NMT command of another master on 0x000, a heartbeat
        or boot-up), or None: the node-0 rule of bring-up (docs/drives.md §5-6)."""
        if self.first_canopen is not None:
            return self.first_canopen
        for node in sorted(self.canopen):
            return f"heartbeat of CANopen node {node} ({self.canopen[node].nmt_state})"
        return None


class Census:
    """Collects frames (`observe`), then `result()` classifies them."""

    def __init__(self, heartbeat_layout: LayoutFn, canopen_frame: CanopenFrameFn | None = None) -> None:
        self._layout = heartbeat_layout
        self._canopen_frame = canopen_frame
        self._frames: list[tuple[int, bytes]] = []

    def observe(self, can_id: int, data: bytes, *, is_remote: bool = False, is_extended: bool = False) -> None:
        """Take one received frame (remote and extended frames are counted as unknown)."""
        key = can_id | (0x8000_0000 if is_extended else 0) | (0x4000_0000 if is_remote else 0)
        self._frames.append((key, bytes(data)))

    def result(self) -> ListenResult:
        out = ListenResult(frames=len(self._frames))
        standard = [(i, d) for i, d in self._frames if i <= 0x7FF]
        for can_id, data in standard:
            node, cmd = can_id >> 5, can_id & 0x1F
            if len(data) == 8 and cmd in (ODRIVE_HEARTBEAT, ODRIVE_ENCODER):
                heard = out.odrives.setdefault(node, OdriveHeard(node))
                if cmd == ODRIVE_HEARTBEAT:
                    heard.heartbeats += 1
                    heard.heartbeat, heard.layout = data, self._layout(data)
                else:
                    heard.encoder_frames += 1
        out.odrives = {n: h for n, h in out.odrives.items() if h.confirmed}
        for key, data in self._frames:
            claimed = key <= 0x7FF and key >> 5 in out.odrives
            if out.first_canopen is None and self._canopen_frame is not None and key <= 0x7FF \
                    and (key == 0x000 or not claimed):  # ODrive node 0 sends nothing on 0x000 with 2 bytes
                out.first_canopen = self._canopen_frame(key, data)
            if claimed:
                continue  # an ODrive's frame, whatever CANopen service its id resembles
            if not self._canopen(out, key, data):
                out.unknown[key] = out.unknown.get(key, 0) + 1
        return out

    @staticmethod
    def _canopen(out: ListenResult, can_id: int, data: bytes) -> bool:
        if 0x701 <= can_id <= 0x77F and len(data) == 1 and data[0] in NMT_STATE_NAMES:
            node = out.canopen.setdefault(can_id - 0x700, CanopenHeard(can_id - 0x700))
            node.nmt_state = NMT_STATE_NAMES[data[0]]
            if data[0] == 0x00:
                node.boot_ups += 1
            else:
                node.heartbeats += 1
            return True
        if 0x081 <= can_id <= 0x0FF and len(data) == 8:
            out.emcy_candidates[can_id - 0x080] = out.emcy_candidates.get(can_id - 0x080, 0) + 1
            out.emcy_last[can_id - 0x080] = data
            return False  # still counted as unknown unless an SDO answer confirms the node
        return False
