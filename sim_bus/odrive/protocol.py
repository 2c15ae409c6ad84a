"""CANSimple frame codec of ODrive firmware 0.5.x, written from ODrive's DBC for 0.5.6 (pure).

Arbitration id = node_id << 5 | cmd_id (11-bit); payloads little-endian:
  0x01 Heartbeat (device → host, 8 bytes): u32 axis_error, u8 axis_state, byte 5 bit 0
       motor-error flag, byte 6 bit 0 encoder-error flag, byte 7 bit 0 controller-error flag,
       byte 7 bit 7 trajectory-done flag.
  0x09 Get_Encoder_Estimates (device → host, 8 bytes): f32 pos [motor rev], f32 vel [motor rev/s].
  0x02 Estop (any length).
  0x07 Set_Axis_State (4 or 8 bytes): u32 requested state.
  0x0B Set_Controller_Mode (8 bytes): u32 control_mode, u32 input_mode.
  0x0D Set_Input_Vel (8 bytes): f32 vel [motor rev/s], f32 torque_ff [Nm].
  0x0F Set_Limits (8 bytes): f32 vel_limit [motor rev/s], f32 current_limit [A].
  0x18 Clear_Errors (any length).

Error bits: the 0.5.x axis errors of the DBC (`ODRIVE_0_5_ERRORS`); firmware 0.6.x uses other
values (`ODRIVE_0_6_ERRORS`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

# Command ids (CANSimple, 0.5.x).
CMD_HEARTBEAT: Final = 0x01
CMD_ESTOP: Final = 0x02
CMD_SET_AXIS_STATE: Final = 0x07
CMD_GET_ENCODER_ESTIMATES: Final = 0x09
CMD_SET_CONTROLLER_MODE: Final = 0x0B
CMD_SET_INPUT_VEL: Final = 0x0D
CMD_SET_LIMITS: Final = 0x0F
CMD_CLEAR_ERRORS: Final = 0x18
# Ids the device sends (a data frame with one of these and our node id is not for us).
DEVICE_TO_HOST_CMDS: Final = frozenset({0x01, 0x03, 0x04, 0x05, 0x09, 0x0A, 0x14, 0x15, 0x17, 0x1C, 0x1D})
# Payload lengths [bytes] a command accepts; commands not listed take any length.
PAYLOAD_LENGTHS: Final[dict[int, tuple[int, ...]]] = {
    CMD_SET_AXIS_STATE: (4, 8),
    CMD_SET_CONTROLLER_MODE: (8,),
    CMD_SET_INPUT_VEL: (8,),
    CMD_SET_LIMITS: (8,),
}

# Axis states and modes.
STATE_IDLE: Final = 1
STATE_CLOSED_LOOP_CONTROL: Final = 8
CONTROL_MODE_VELOCITY: Final = 2
INPUT_MODE_PASSTHROUGH: Final = 1
INPUT_MODE_VEL_RAMP: Final = 2
MAX_CONTROL_MODE: Final = 3
MAX_INPUT_MODE: Final = 8
STATE_NAMES: Final = {0: "UNDEFINED", 1: "IDLE", 8: "CLOSED_LOOP_CONTROL"}

_U32 = struct.Struct("<I")
_U32U32 = struct.Struct("<II")
_FF = struct.Struct("<ff")
_HEARTBEAT = struct.Struct("<IBBBB")


@dataclass(frozen=True, slots=True)
class AxisErrorBits:
    """axis_error bits the emulation sets."""

    watchdog_timer_expired: int = 0x0000_0800
    estop_requested: int = 0x0000_4000
    motor_failed: int = 0x0000_0040


ODRIVE_0_5_ERRORS = AxisErrorBits()
ODRIVE_0_6_ERRORS = AxisErrorBits(
    watchdog_timer_expired=0x0100_0000, estop_requested=0x0200_0000, motor_failed=0x0000_0020
)


def arbitration_id(node_id: int, cmd: int) -> int:
    """The 11-bit id of command cmd for node node_id."""
    return node_id << 5 | cmd


def decode_u32(data: bytes) -> int:
    """The first u32 of a payload (Set_Axis_State: the requested state)."""
    (value,) = _U32.unpack_from(data)
    return int(value)


def decode_u32_pair(data: bytes) -> tuple[int, int]:
    """Two u32 (Set_Controller_Mode: control_mode, input_mode); data is 8 bytes."""
    first, second = _U32U32.unpack(data)
    return int(first), int(second)


decode_f32_pair: Final[Callable[[bytes], tuple[float, float]]] = _FF.unpack
"""Two f32 (Set_Input_Vel: vel, torque_ff; Set_Limits: vel_limit, current_limit); data is 8 bytes.
(struct's own unpack, no Python call around it: Set_Input_Vel arrives twice a cycle.)"""


def encode_heartbeat(axis_error: int, axis_state: int, motor_error: bool) -> bytes:
    """Heartbeat (0x01), 8 bytes as the 0.5.6 DBC lays them out."""
    return _HEARTBEAT.pack(
        axis_error & 0xFFFF_FFFF,
        axis_state & 0xFF,
        1 if motor_error else 0,  # Motor_Error_Flag, bit 40
        0,  # Encoder_Error_Flag, bit 48
        0x80,  # Controller_Error_Flag (bit 56) 0, Trajectory_Done_Flag (bit 63) 1: the firmware's initial value
    )


def encode_encoder_estimates(pos_rev: float, vel_rev_s: float) -> bytes:
    """Get_Encoder_Estimates (0x09): f32 pos [rev], f32 vel [rev/s]."""
    return _FF.pack(pos_rev, vel_rev_s)
