"""CANSimple frame codec of ODrive firmware 0.6.x, written from ODrive's DBC for 0.6.10 (pure).

Arbitration id = node_id << 5 | cmd_id (11-bit); payloads little-endian. What differs from 0.5:
  0x00 Get_Version (device → host, 8 bytes, on request): u8 protocol version (2), u8 hw major
       (the product line: 4 Pro, 5 S1, 6 Micro), u8 hw minor, u8 hw variant, u8 fw major,
       u8 fw minor, u8 fw revision, u8 fw unreleased.
  0x01 Heartbeat (8 bytes): u32 axis_error = active_errors | disarm_reason, u8 axis_state,
       u8 procedure_result, byte 6 bit 0 trajectory_done, byte 7 unused (0).
  0x03 Get_Error (device → host, 8 bytes, on request): u32 active_errors, u32 disarm_reason.
  0x04 RxSdo (host → device): u8 opcode (0 read, 1 write), u16 endpoint id, u8 reserved, value.
  0x05 TxSdo (device → host): u8 reserved, u16 endpoint id, u8 reserved, value.
  0x18 Clear_Errors: u8 identify (1 blinks the LED).
A request is a remote frame or a data frame without payload (both accepted, as on the drive).
Error bits are ODriveError; procedure results and product lines as below.
"""

from __future__ import annotations

import struct
from typing import Final

# Command ids.
CMD_GET_VERSION: Final = 0x00
CMD_HEARTBEAT: Final = 0x01
CMD_ESTOP: Final = 0x02
CMD_GET_ERROR: Final = 0x03
CMD_RX_SDO: Final = 0x04
CMD_TX_SDO: Final = 0x05
CMD_SET_AXIS_STATE: Final = 0x07
CMD_GET_ENCODER_ESTIMATES: Final = 0x09
CMD_SET_CONTROLLER_MODE: Final = 0x0B
CMD_SET_INPUT_POS: Final = 0x0C
CMD_SET_INPUT_VEL: Final = 0x0D
CMD_SET_INPUT_TORQUE: Final = 0x0E
CMD_SET_LIMITS: Final = 0x0F
CMD_CLEAR_ERRORS: Final = 0x18
REQUEST_CMDS: Final = frozenset({CMD_GET_VERSION, CMD_GET_ERROR})  # answered when requested
# Ids only the device sends: a data frame with one of these and our node id is not for us.
DEVICE_TO_HOST_CMDS: Final = frozenset({0x01, 0x05, 0x09, 0x14, 0x15, 0x17, 0x1C, 0x1D})
SETPOINT_CMDS: Final = frozenset({CMD_SET_INPUT_POS, CMD_SET_INPUT_VEL, CMD_SET_INPUT_TORQUE})
PAYLOAD_LENGTHS: Final[dict[int, tuple[int, ...]]] = {
    CMD_SET_AXIS_STATE: (4, 8),
    CMD_SET_CONTROLLER_MODE: (8,),
    CMD_SET_INPUT_VEL: (8,),
    CMD_SET_LIMITS: (8,),
    CMD_CLEAR_ERRORS: (0, 1),  # the DBC says 1; a 0-byte Clear_Errors is reported to work too
}

PROTOCOL_VERSION: Final = 2  # "Always reported as 2"
FIRST_VERSION_REPLY: Final = (0, 6, 9)  # the emulator answers Get_Version from this firmware on
SDO_READ: Final = 0
SDO_WRITE: Final = 1


class OdriveError:
    """ODriveError bits (0.6.10 DBC)."""

    INITIALIZING: Final = 0x0000_0001
    DRV_FAULT: Final = 0x0000_0020
    DC_BUS_UNDER_VOLTAGE: Final = 0x0000_0200
    WATCHDOG_TIMER_EXPIRED: Final = 0x0100_0000
    ESTOP_REQUESTED: Final = 0x0200_0000


class ProcedureResult:
    SUCCESS: Final = 0
    BUSY: Final = 1
    DISARMED: Final = 3


PRODUCT_LINES: Final[dict[str, tuple[int, int, int]]] = {
    # (hw major = product line, hw minor, hw variant); minor/variant are this emulator's, not a real board's
    "pro": (4, 4, 58),
    "s1": (5, 2, 0),
    "micro": (6, 1, 0),
}

_HEARTBEAT = struct.Struct("<IBBBB")
_VERSION = struct.Struct("<8B")
_ERRORS = struct.Struct("<II")
_SDO_HEAD = struct.Struct("<BHB")


def encode_heartbeat(axis_error: int, axis_state: int, procedure_result: int, trajectory_done: bool) -> bytes:
    """Heartbeat (0x01), 8 bytes as the 0.6.10 DBC lays them out (byte 7 unused)."""
    return _HEARTBEAT.pack(axis_error & 0xFFFF_FFFF, axis_state & 0xFF, procedure_result & 0xFF,
                           1 if trajectory_done else 0, 0)


def encode_version(hw: tuple[int, int, int], fw: tuple[int, int, int], unreleased: bool = False) -> bytes:
    """Get_Version (0x00) reply: protocol version, hw major/minor/variant, fw major/minor/revision/unreleased."""
    return _VERSION.pack(PROTOCOL_VERSION, *hw, *fw, 1 if unreleased else 0)


def encode_errors(active_errors: int, disarm_reason: int) -> bytes:
    """Get_Error (0x03) reply: u32 active_errors, u32 disarm_reason."""
    return _ERRORS.pack(active_errors & 0xFFFF_FFFF, disarm_reason & 0xFFFF_FFFF)


def decode_sdo_request(data: bytes) -> tuple[int, int, bytes]:
    """(opcode, endpoint id, value bytes) of an RxSdo payload; ValueError if shorter than 4 bytes."""
    if len(data) < _SDO_HEAD.size:
        raise ValueError(f"RxSdo has {len(data)} bytes, expected at least 4")
    opcode, endpoint_id, _ = _SDO_HEAD.unpack_from(data)
    return int(opcode), int(endpoint_id), data[_SDO_HEAD.size:]


def encode_sdo_reply(endpoint_id: int, value: bytes) -> bytes:
    """TxSdo (0x05): reserved, u16 endpoint id, reserved, value bytes (4 + len(value) bytes)."""
    return _SDO_HEAD.pack(0, endpoint_id, 0) + value
