"""CANopen (CiA 301) frames the CiA 402 driver sends and parses, and its PDOs: pure functions, no bus.

COB-ids of the predefined connection set (11-bit): NMT 0x000, SYNC 0x080, EMCY 0x080 + node,
TPDO1..4 0x180/0x280/0x380/0x480 + node, RPDO1..4 0x200/0x300/0x400/0x500 + node,
SDO server -> client 0x580 + node, client -> server 0x600 + node, heartbeat 0x700 + node.
All multi-byte values little-endian.

PDOs: the fixed layouts the bring-up maps (`drivers.cia402.bring_up`: RPDO1, TPDO1, TPDO2):
RPDO1 = u16 controlword + i32 target velocity [counts/s], TPDO1 = u16 statusword + i8 modes of
operation display, TPDO2 = i32 position actual [counts] + i32 velocity actual [counts/s].

SDO: only expedited transfers (at most 4 data bytes), which is all a drive bring-up needs;
canopen's own `SdoClient` blocks on a condition variable waiting for the answer, so the
driver hand-encodes these frames and matches the answers in its frame handler instead.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final

import can
from canopen.emcy import EmcyError
from canopen.nmt import NMT_STATES
from canopen.sdo.constants import (
    EXPEDITED,
    REQUEST_DOWNLOAD,
    REQUEST_UPLOAD,
    RESPONSE_ABORTED,
    RESPONSE_DOWNLOAD,
    RESPONSE_UPLOAD,
    SIZE_SPECIFIED,
)

from drivers.can_port import BadFrame

__all__ = [
    "COB_EMCY",
    "COB_HEARTBEAT",
    "COB_NMT",
    "COB_RPDO",
    "COB_SDO_RX",
    "COB_SDO_TX",
    "COB_SYNC",
    "COB_TPDO",
    "NMT_ENTER_PRE_OPERATIONAL",
    "NMT_START",
    "NMT_STATE_OPERATIONAL",
    "NMT_STATE_PRE_OPERATIONAL",
    "SdoAnswer",
    "decode_emcy",
    "decode_heartbeat",
    "decode_sdo_answer",
    "decode_tpdo_feedback",
    "decode_tpdo_status",
    "describe_emcy",
    "describe_sdo_abort",
    "encode_heartbeat",
    "encode_nmt",
    "encode_rpdo",
    "encode_sdo_download",
    "encode_sdo_upload",
    "encode_sync",
    "nmt_state_name",
    "pdo_mapping_entry",
]

COB_NMT: Final = 0x000  # network management, host -> all nodes: u8 command, u8 node id
COB_SYNC: Final = 0x080  # host -> all nodes, no payload: csv mode, once per control cycle
COB_EMCY: Final = 0x080  # + node id; drive -> host: u16 error code, u8 error register, 5 bytes
COB_TPDO: Final = (0x180, 0x280, 0x380, 0x480)  # + node id; drive -> host (TPDO1 and TPDO2 mapped)
COB_RPDO: Final = (0x200, 0x300, 0x400, 0x500)  # + node id; host -> drive (RPDO1 mapped)
COB_SDO_TX: Final = 0x580  # server (drive) -> client (us), + node id
COB_SDO_RX: Final = 0x600  # client -> server, + node id
COB_HEARTBEAT: Final = 0x700  # + node id; both ways: u8 NMT state (the drive's, and the host's own)

NMT_START: Final = 0x01  # to OPERATIONAL: PDOs flow
NMT_STOP: Final = 0x02  # to STOPPED
NMT_ENTER_PRE_OPERATIONAL: Final = 0x80  # to PRE-OPERATIONAL: SDOs only (the bring-up configures here)
NMT_RESET_NODE: Final = 0x81  # reset the application
NMT_RESET_COMMUNICATION: Final = 0x82  # reset the communication objects

NMT_STATE_BOOT_UP: Final = 0x00  # heartbeat state: just booted
NMT_STATE_STOPPED: Final = 0x04  # heartbeat state
NMT_STATE_OPERATIONAL: Final = 0x05  # heartbeat state
NMT_STATE_PRE_OPERATIONAL: Final = 0x7F  # heartbeat state

_SDO_HEAD = struct.Struct("<BHB")  # command specifier, index, subindex
_SDO_ABORT = struct.Struct("<BHBI")
_EMCY = struct.Struct("<HB5s")
_RPDO1_FRAME = struct.Struct("<Hi")  # controlword, target velocity [counts/s]
_TPDO1_FRAME = struct.Struct("<Hb")  # statusword, modes of operation display
_TPDO2_FRAME = struct.Struct("<ii")  # position actual [counts], velocity actual [counts/s]

# The common SDO abort codes (CiA 301 table 22), for messages.
_SDO_ABORT_TEXT: Final[dict[int, str]] = {
    0x05040000: "SDO protocol timed out",
    0x05040001: "command specifier not valid",
    0x06010000: "unsupported access to an object",
    0x06010001: "attempt to read a write-only object",
    0x06010002: "attempt to write a read-only object",
    0x06020000: "object does not exist in the object dictionary",
    0x06040041: "object cannot be mapped to the PDO",
    0x06040042: "the mapped objects would exceed the PDO length",
    0x06040043: "general parameter incompatibility",
    0x06040047: "general internal incompatibility in the device",
    0x06060000: "access failed due to a hardware error",
    0x06070010: "data type does not match, length of service parameter does not match",
    0x06090011: "sub-index does not exist",
    0x06090030: "invalid value for parameter",
    0x06090031: "value of parameter written too high",
    0x06090032: "value of parameter written too low",
    0x08000000: "general error",
    0x08000020: "data cannot be transferred or stored to the application",
    0x08000021: "data cannot be transferred because of local control",
    0x08000022: "data cannot be transferred in the present device state",
}

# Common CiA 402 EMCY codes (CiA 402-2 annex), finer than canopen's classes.
_EMCY_TEXT: Final[dict[int, str]] = {
    0x2310: "continuous over current",
    0x2320: "short circuit",
    0x3210: "DC link over voltage",
    0x3220: "DC link under voltage",
    0x4210: "excess temperature device",
    0x5441: "enable input off",
    0x7121: "motor blocked",
    0x7300: "sensor",
    0x8110: "CAN overrun",
    0x8120: "CAN in error passive mode",
    0x8130: "life guard or heartbeat error",
    0x8140: "recovered from bus off",
    0x8611: "following error",
}


def _frame(can_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, dlc=len(data), is_extended_id=False)


def _check_node(node_id: int) -> None:
    if not 1 <= node_id <= 127:
        raise ValueError(f"CANopen node id must be 1..127, got {node_id}")


def encode_nmt(command: int, node_id: int) -> can.Message:
    """NMT module control (0x000): [command, node id]; node 0 addresses every node."""
    if not 0 <= node_id <= 127:
        raise ValueError(f"NMT node id must be 0..127, got {node_id}")
    return _frame(COB_NMT, bytes((command, node_id)))


def encode_sync() -> can.Message:
    """SYNC (0x080) without a counter: no payload."""
    return _frame(COB_SYNC, b"")


def encode_heartbeat(node_id: int, nmt_state: int = NMT_STATE_OPERATIONAL) -> can.Message:
    """Heartbeat (0x700 + node) of a producer in NMT state `nmt_state` (the master's own)."""
    _check_node(node_id)
    return _frame(COB_HEARTBEAT + node_id, bytes((nmt_state & 0x7F,)))


def encode_sdo_download(node_id: int, index: int, subindex: int, data: bytes) -> can.Message:
    """Expedited SDO download request (0x600 + node): write 1..4 bytes to index:subindex.

    Command byte 0x20 | (4 - n) << 2 | expedited | size indicated: 0x2F, 0x2B, 0x27, 0x23
    for 1, 2, 3, 4 bytes; data padded with zeros to 8 bytes.
    """
    _check_node(node_id)
    n = len(data)
    if not 1 <= n <= 4:
        raise ValueError(f"an expedited SDO carries 1..4 bytes, got {n}")
    command = REQUEST_DOWNLOAD | ((4 - n) << 2) | EXPEDITED | SIZE_SPECIFIED
    return _frame(COB_SDO_RX + node_id, _SDO_HEAD.pack(command, index, subindex) + data.ljust(4, b"\x00"))


def encode_sdo_upload(node_id: int, index: int, subindex: int) -> can.Message:
    """SDO upload request (0x600 + node): read index:subindex (command 0x40)."""
    _check_node(node_id)
    return _frame(COB_SDO_RX + node_id, _SDO_HEAD.pack(REQUEST_UPLOAD, index, subindex) + bytes(4))


@dataclass(frozen=True, slots=True)
class SdoAnswer:
    """One SDO server answer: a download acknowledge, an expedited upload value or an abort."""

    kind: str  # "downloaded", "uploaded" or "aborted"
    index: int
    subindex: int
    data: bytes = b""  # uploaded bytes (expedited: 1..4)
    abort_code: int = 0


def decode_sdo_answer(data: bytes | bytearray) -> SdoAnswer:
    """Parse a frame from 0x580 + node; BadFrame for anything this client never asks for."""
    if len(data) != 8:
        raise BadFrame(f"SDO answer has {len(data)} bytes, expected 8")
    command, index, subindex = _SDO_HEAD.unpack_from(data)
    scs = command & 0xE0
    if scs == RESPONSE_DOWNLOAD:
        return SdoAnswer("downloaded", index, subindex)
    if scs == RESPONSE_ABORTED:
        (_, _, _, code) = _SDO_ABORT.unpack(data)
        return SdoAnswer("aborted", index, subindex, abort_code=code)
    if scs == RESPONSE_UPLOAD:
        if not command & EXPEDITED:
            raise BadFrame(f"segmented SDO upload of 0x{index:04X}:{subindex:02X} is not supported")
        n = 4 - ((command >> 2) & 0x3) if command & SIZE_SPECIFIED else 4
        return SdoAnswer("uploaded", index, subindex, data=bytes(data[4:4 + n]))
    raise BadFrame(f"unexpected SDO command specifier 0x{command:02X}")


def decode_emcy(data: bytes | bytearray) -> tuple[int, int]:
    """(error code, error register) of an EMCY frame (0x080 + node, 8 bytes)."""
    if len(data) != _EMCY.size:
        raise BadFrame(f"EMCY has {len(data)} bytes, expected {_EMCY.size}")
    code, register, _ = _EMCY.unpack(data)
    return code, register


def decode_heartbeat(data: bytes | bytearray) -> int:
    """The NMT state (0x00 boot-up, 0x04 stopped, 0x05 operational, 0x7F pre-operational)."""
    if len(data) != 1:
        raise BadFrame(f"heartbeat has {len(data)} bytes, expected 1")
    return data[0] & 0x7F


def nmt_state_name(state: int) -> str:
    """"OPERATIONAL", "PRE-OPERATIONAL", ... ("BOOT-UP" for 0, "NMT_<n>" if unknown)."""
    if state == NMT_STATE_BOOT_UP:
        return "BOOT-UP"
    return NMT_STATES.get(state, f"NMT_{state}")


def describe_emcy(code: int) -> str:
    """A name for an EMCY error code: the CiA 402 name when known, else canopen's class name."""
    text = _EMCY_TEXT.get(code)
    if text is not None:
        return text
    return EmcyError(code, 0, b"", 0.0).get_desc().lower() or "unknown"


def describe_sdo_abort(code: int) -> str:
    return _SDO_ABORT_TEXT.get(code, "unknown abort code")


def pdo_mapping_entry(index: int, subindex: int, bits: int) -> int:
    """A PDO mapping entry (0x1600.. / 0x1A00..): index << 16 | subindex << 8 | length in bits."""
    return (index << 16) | (subindex << 8) | bits


def encode_rpdo(node_id: int, controlword: int, target_counts_s: int) -> can.Message:
    """RPDO1 (0x200 + node): u16 controlword, i32 target velocity [counts/s]; 6 bytes."""
    return can.Message(arbitration_id=COB_RPDO[0] + node_id, data=_RPDO1_FRAME.pack(controlword, target_counts_s),
                       dlc=_RPDO1_FRAME.size, is_extended_id=False)


def decode_tpdo_status(data: bytes | bytearray) -> tuple[int, int]:
    """(statusword, modes of operation display) of TPDO1; BadFrame unless 3 bytes."""
    if len(data) != _TPDO1_FRAME.size:
        raise BadFrame(f"TPDO1 has {len(data)} bytes, expected {_TPDO1_FRAME.size}")
    statusword, mode = _TPDO1_FRAME.unpack(data)
    return statusword, mode


def decode_tpdo_feedback(data: bytes | bytearray) -> tuple[int, int]:
    """(position actual [counts], velocity actual [counts/s]) of TPDO2; BadFrame unless 8 bytes."""
    if len(data) != _TPDO2_FRAME.size:
        raise BadFrame(f"TPDO2 has {len(data)} bytes, expected {_TPDO2_FRAME.size}")
    position, velocity = _TPDO2_FRAME.unpack(data)
    return position, velocity
