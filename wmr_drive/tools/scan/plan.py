"""Which read-only requests the scan may send on a bus, given what it heard (pure).

A request is safe when no device known to be on the bus reads its id as a command:
- ODrive requests (Get_Version 0x00, Get_Bus_Voltage_Current 0x17: remote frames) have id
  node << 5 | cmd; a CANopen node reads 0x000 (NMT), 0x200-0x57F (RPDO1-4 of node id & 0x7F)
  and 0x600-0x67F (SDO requests) as commands, so the request is skipped when that CANopen node
  is known (heard, or found by the sweep).
- Node 0's Get_Version id is 0x000, CANopen's NMT id: as at bring-up (drivers.odrive.detect),
  node 0 is asked only after listening at least CANOPEN_LISTEN_S with no CANopen traffic, and
  never when its heartbeat has the 0.5 layout (0.5 does not answer; it is taken for 0.5).
- An SDO upload request to node n goes out on 0x600 + n, a CANSimple command to ODrive node
  (0x600 + n) >> 5 (nodes 48-51): skipped for every ODrive node heard.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Final

CMD_GET_VERSION: Final = 0x00
CMD_GET_BUS_VOLTAGE_CURRENT: Final = 0x17
CANOPEN_LISTEN_S: Final = 0.5  # drivers.odrive.detect.DEFAULT_CANOPEN_LISTEN_S: listen this long before 0x000
SDO_REQUEST_BASE: Final = 0x600
CANOPEN_NODES: Final = range(1, 128)
LOW_BUS_VOLTAGE_V: Final = 12.0  # the lowest supply ODrive boards are specified for


@dataclass(frozen=True, slots=True)
class Decision:
    """Send (skip_reason None) or skip one request."""

    node_id: int
    can_id: int
    skip_reason: str | None = None

    @property
    def send(self) -> bool:
        return self.skip_reason is None


def canopen_command_node(can_id: int) -> int | None:
    """The CANopen node that reads a frame on can_id as a command (0 for NMT: every node), or None."""
    if can_id == 0x000:
        return 0
    function, node = can_id & 0x780, can_id & 0x7F
    if node == 0:
        return None
    if function in (0x200, 0x300, 0x400, 0x500, SDO_REQUEST_BASE):
        return node
    return None


def _canopen_conflict(can_id: int, canopen_nodes: Iterable[int]) -> str | None:
    target = canopen_command_node(can_id)
    nodes = set(canopen_nodes)
    if target is None or not nodes:
        return None
    if target == 0:
        return f"0x{can_id:03X} is CANopen NMT and CANopen node(s) {sorted(nodes)} are on the bus"
    if target in nodes:
        return f"0x{can_id:03X} is a command id of CANopen node {target}, which is on the bus"
    return None


def version_requests(odrive_layouts: dict[int, str], canopen_nodes: Iterable[int], listened_s: float,
                     canopen_seen: str | None) -> list[Decision]:
    """Get_Version for each ODrive node heard (layout "0.5"/"0.6" by node), or why not."""
    out = []
    for node in sorted(odrive_layouts):
        can_id = node << 5 | CMD_GET_VERSION
        reason = _canopen_conflict(can_id, canopen_nodes)
        if node == 0 and reason is None:
            if odrive_layouts[node] == "0.5":
                reason = "node 0 with a 0.5 heartbeat layout is not asked (its Get_Version id 0x000 is CANopen NMT)"
            elif canopen_seen is not None:
                reason = f"node 0's Get_Version id 0x000 is CANopen NMT and CANopen traffic was heard ({canopen_seen})"
            elif listened_s < CANOPEN_LISTEN_S - 1e-9:
                reason = (f"node 0's Get_Version id 0x000 is CANopen NMT: listen at least {CANOPEN_LISTEN_S} s "
                          "(--listen-s) before it is asked")
        out.append(Decision(node, can_id, reason))
    return out


def bus_voltage_requests(odrive_nodes: Iterable[int], canopen_nodes: Iterable[int]) -> list[Decision]:
    """Get_Bus_Voltage_Current for each ODrive node, or why not."""
    nodes = list(canopen_nodes)
    return [Decision(n, n << 5 | CMD_GET_BUS_VOLTAGE_CURRENT, _canopen_conflict(n << 5 | CMD_GET_BUS_VOLTAGE_CURRENT,
                                                                                  nodes))
            for n in sorted(set(odrive_nodes))]


def _odrive_conflict(can_id: int, odrive_nodes: Iterable[int]) -> str | None:
    odrive = can_id >> 5
    return f"0x{can_id:03X} is a command to ODrive node {odrive}, which is on the bus" if odrive in set(odrive_nodes) \
        else None


def sdo_sweep(odrive_nodes: Iterable[int]) -> list[Decision]:
    """The SDO upload request of 0x1000 for CANopen nodes 1-127, skipping ids an ODrive heard reads."""
    heard = set(odrive_nodes)
    return [Decision(node, SDO_REQUEST_BASE + node, _odrive_conflict(SDO_REQUEST_BASE + node, heard))
            for node in CANOPEN_NODES]


def sdo_answer_nodes(decisions: Iterable[Decision], odrive_nodes: Iterable[int]) -> dict[int, int]:
    """{SDO response id 0x580 + n: n} of the sweep's requests sent, minus the ids an ODrive heard sends on
    (0x581-0x5FF are ODrive nodes 44-47's: such a node's frames are no SDO answers)."""
    heard = set(odrive_nodes)
    return {0x580 + d.node_id: d.node_id for d in decisions if d.send and (0x580 + d.node_id) >> 5 not in heard}


def identity_reads(answered: Iterable[int], heard_canopen: Iterable[int],
                   odrive_nodes: Iterable[int]) -> list[Decision]:
    """The identity reads (0x1000, 0x1018:1-4, 0x1008) of each CANopen node: those that answered the
    sweep, and those only heard (a heartbeat or boot-up), skipping a node whose SDO request id an
    ODrive heard reads as a command (it stays listed, with the NMT state it was heard in)."""
    heard = set(odrive_nodes)
    nodes = sorted(set(answered) | set(heard_canopen))
    return [Decision(n, SDO_REQUEST_BASE + n, _odrive_conflict(SDO_REQUEST_BASE + n, heard)) for n in nodes]


def bus_voltage_warning(node_id: int, bus_voltage_v: float | None, low_v: float = LOW_BUS_VOLTAGE_V) -> str | None:
    """A warning when an ODrive's DC bus is below low_v [V] (an undervolted or sagging supply)."""
    if bus_voltage_v is None or bus_voltage_v >= low_v:
        return None
    return (f"ODrive node {node_id}: bus voltage {bus_voltage_v:.1f} V is below {low_v:.1f} V: check the supply "
            "(battery charge, wiring, fuse) before enabling the motors")
