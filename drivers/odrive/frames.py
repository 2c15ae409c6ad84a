"""ODrive CANSimple (firmware 0.5.x) frames: ids, enums, axis error names, pure encode/decode.

Protocol facts (ODrive's DBC for 0.5.6, /work/shared/reference/odrive-cansimple.dbc):
arbitration id = node_id << 5 | cmd_id on 11-bit ids, all values little-endian. The drive sends
Heartbeat (0x01, every 100 ms by default) and Get_Encoder_Estimates (0x09, every 10 ms by
default) cyclically; the host never uses remote (RTR) requests, which some adapters cannot send.

Units: the drive speaks motor turns (rev, rev/s). The functions here are pure (no bus): they
build or parse one frame.
"""

from __future__ import annotations

import math
import struct
from enum import IntEnum
from typing import Final

import can

from drivers.can_port import BadFrame

__all__ = [
    "AXIS_ERROR_NAMES",
    "AXIS_STATE_NAMES",
    "CMD_CLEAR_ERRORS",
    "CMD_ESTOP",
    "CMD_GET_ENCODER_ERROR",
    "CMD_GET_ENCODER_ESTIMATES",
    "CMD_GET_MOTOR_ERROR",
    "CMD_HEARTBEAT",
    "CMD_REBOOT",
    "CMD_SET_AXIS_STATE",
    "CMD_SET_CONTROLLER_MODE",
    "CMD_SET_INPUT_VEL",
    "CMD_SET_LIMITS",
    "MAX_NODE_ID",
    "AxisError",
    "AxisState",
    "BadFrame",
    "ControlMode",
    "InputMode",
    "arbitration_id",
    "axis_state_name",
    "decode_encoder_estimates",
    "decode_heartbeat",
    "describe_axis_error",
    "encode_clear_errors",
    "encode_estop",
    "encode_set_axis_state",
    "encode_set_controller_mode",
    "encode_set_input_vel",
    "encode_set_limits",
    "split_arbitration_id",
]

# --- command ids (low 5 bits of the arbitration id) -------------------------------------------
CMD_HEARTBEAT: Final = 0x01  # drive -> host, u32 axis_error, u8 axis_state, 3 flag bytes
CMD_ESTOP: Final = 0x02  # host -> drive, no payload (not in the DBC; in the 0.5.x docs)
CMD_GET_MOTOR_ERROR: Final = 0x03
CMD_GET_ENCODER_ERROR: Final = 0x04
CMD_SET_AXIS_STATE: Final = 0x07  # host -> drive, u32 requested state
CMD_GET_ENCODER_ESTIMATES: Final = 0x09  # drive -> host, f32 pos [rev], f32 vel [rev/s]
CMD_SET_CONTROLLER_MODE: Final = 0x0B  # host -> drive, u32 control_mode, u32 input_mode
CMD_SET_INPUT_VEL: Final = 0x0D  # host -> drive, f32 vel [rev/s], f32 torque_ff [Nm]
CMD_SET_LIMITS: Final = 0x0F  # host -> drive, f32 vel_limit [rev/s], f32 current_limit [A]
CMD_REBOOT: Final = 0x16
CMD_CLEAR_ERRORS: Final = 0x18  # host -> drive, no payload in 0.5.x (0.6.x: u8 identify)

MAX_NODE_ID: Final = 0x3F  # 6 bits of node id above the 5-bit command id


class AxisState(IntEnum):
    """Axis states (DBC value table of Axis_State / Axis_Requested_State)."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8
    LOCKIN_SPIN = 9
    ENCODER_DIR_FIND = 10
    HOMING = 11
    ENCODER_HALL_POLARITY_CALIBRATION = 12
    ENCODER_HALL_PHASE_CALIBRATION = 13


class ControlMode(IntEnum):
    """Controller control modes (DBC value table of Control_Mode)."""

    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(IntEnum):
    """Controller input modes (DBC value table of Input_Mode)."""

    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7
    TUNING = 8


class AxisError:
    """Axis error bits of firmware 0.5.6 (the DBC's Axis_Error value table, odrive-interface.yaml).

    Note: 0x01000000 WATCHDOG_TIMER_EXPIRED and 0x02000000 ESTOP_REQUESTED are the 0.6.x
    `ODriveError` values; in 0.5.x the heartbeat carries the axis error, where they are 0x800
    and 0x4000.
    """

    NONE: Final = 0x00000000
    INVALID_STATE: Final = 0x00000001
    MOTOR_FAILED: Final = 0x00000040
    SENSORLESS_ESTIMATOR_FAILED: Final = 0x00000080
    ENCODER_FAILED: Final = 0x00000100
    CONTROLLER_FAILED: Final = 0x00000200
    WATCHDOG_TIMER_EXPIRED: Final = 0x00000800
    MIN_ENDSTOP_PRESSED: Final = 0x00001000
    MAX_ENDSTOP_PRESSED: Final = 0x00002000
    ESTOP_REQUESTED: Final = 0x00004000
    HOMING_WITHOUT_ENDSTOP: Final = 0x00020000
    OVER_TEMP: Final = 0x00040000
    UNKNOWN_POSITION: Final = 0x00080000


AXIS_ERROR_NAMES: Final[dict[int, str]] = {
    value: name
    for name, value in vars(AxisError).items()
    if name.isupper() and isinstance(value, int) and value != 0
}
"""Axis error bit -> name, lowest bit first."""
_KNOWN_AXIS_ERROR_BITS: Final = sum(AXIS_ERROR_NAMES)

AXIS_STATE_NAMES: Final[dict[int, str]] = {state.value: state.name for state in AxisState}

# --- frame layouts (precompiled; all little-endian, 8-byte frames where the DBC says 8) -------
_U32_PAD4 = struct.Struct("<I4x")  # Set_Axis_State: u32 + 4 unused bytes (DBC length 8)
_U32_U32 = struct.Struct("<II")  # Set_Controller_Mode
_F32_F32 = struct.Struct("<ff")  # Set_Input_Vel, Set_Limits, Get_Encoder_Estimates
_HEARTBEAT = struct.Struct("<IB3x")  # u32 axis_error, u8 axis_state, 3 flag bytes not used here

_FLOAT32_MAX = 3.4028234663852886e38
_EMPTY = b""


def arbitration_id(node_id: int, cmd_id: int) -> int:
    """The 11-bit CAN id of command `cmd_id` (0..31) for node `node_id` (0..63)."""
    if not 0 <= node_id <= MAX_NODE_ID:
        raise ValueError(f"ODrive node id must be 0..{MAX_NODE_ID}, got {node_id}")
    if not 0 <= cmd_id <= 0x1F:
        raise ValueError(f"CANSimple command id must be 0..31, got {cmd_id}")
    return node_id << 5 | cmd_id


def split_arbitration_id(can_id: int) -> tuple[int, int]:
    """(node_id, cmd_id) of an 11-bit CANSimple id."""
    return can_id >> 5, can_id & 0x1F


def _frame(node_id: int, cmd_id: int, data: bytes) -> can.Message:
    return can.Message(
        arbitration_id=arbitration_id(node_id, cmd_id),
        data=data,
        dlc=len(data),
        is_extended_id=False,
    )


def _check_f32(name: str, value: float) -> None:
    if not math.isfinite(value) or abs(value) > _FLOAT32_MAX:
        raise ValueError(f"{name} must be a finite float32, got {value!r}")


def encode_set_axis_state(node_id: int, state: int) -> can.Message:
    """Set_Axis_State (0x07): request axis state `state` (e.g. AxisState.CLOSED_LOOP_CONTROL)."""
    return _frame(node_id, CMD_SET_AXIS_STATE, _U32_PAD4.pack(state))


def encode_set_controller_mode(node_id: int, control_mode: int, input_mode: int) -> can.Message:
    """Set_Controller_Mode (0x0B): u32 control_mode in bytes 0-3, u32 input_mode in bytes 4-7."""
    return _frame(node_id, CMD_SET_CONTROLLER_MODE, _U32_U32.pack(control_mode, input_mode))


def encode_set_input_vel(node_id: int, vel_rev_s: float, torque_ff_nm: float = 0.0) -> can.Message:
    """Set_Input_Vel (0x0D): motor speed [rev/s] and torque feed-forward [Nm], both f32.

    Raises ValueError for a non-finite or out-of-float32-range value (never send NaN to a motor).
    """
    _check_f32("vel_rev_s", vel_rev_s)
    _check_f32("torque_ff_nm", torque_ff_nm)
    return _frame(node_id, CMD_SET_INPUT_VEL, _F32_F32.pack(vel_rev_s, torque_ff_nm))


def encode_clear_errors(node_id: int) -> can.Message:
    """Clear_Errors (0x18): no payload (DBC length 0)."""
    return _frame(node_id, CMD_CLEAR_ERRORS, _EMPTY)


def encode_estop(node_id: int) -> can.Message:
    """Estop (0x02): no payload; the axis goes to IDLE with ESTOP_REQUESTED set."""
    return _frame(node_id, CMD_ESTOP, _EMPTY)


def encode_set_limits(node_id: int, vel_limit_rev_s: float, current_limit_a: float) -> can.Message:
    """Set_Limits (0x0F): f32 velocity limit [motor rev/s] in bytes 0-3, f32 current limit [A] in 4-7."""
    _check_f32("vel_limit_rev_s", vel_limit_rev_s)
    _check_f32("current_limit_a", current_limit_a)
    return _frame(node_id, CMD_SET_LIMITS, _F32_F32.pack(vel_limit_rev_s, current_limit_a))


def decode_heartbeat(data: bytes | bytearray) -> tuple[int, int]:
    """(axis_error bits, axis_state) of a Heartbeat (0x01) payload; BadFrame unless 8 bytes."""
    if len(data) != _HEARTBEAT.size:
        raise BadFrame(f"heartbeat has {len(data)} bytes, expected {_HEARTBEAT.size}")
    axis_error, axis_state = _HEARTBEAT.unpack(data)
    return axis_error, axis_state


def decode_encoder_estimates(data: bytes | bytearray) -> tuple[float, float]:
    """(pos [motor rev], vel [motor rev/s]) of a Get_Encoder_Estimates (0x09) payload.

    Raises BadFrame unless the payload is 8 bytes holding two finite float32 values.
    """
    if len(data) != _F32_F32.size:
        raise BadFrame(f"encoder estimates have {len(data)} bytes, expected {_F32_F32.size}")
    pos_rev, vel_rev_s = _F32_F32.unpack(data)
    if not (math.isfinite(pos_rev) and math.isfinite(vel_rev_s)):
        raise BadFrame(f"encoder estimates not finite: pos={pos_rev!r} rev, vel={vel_rev_s!r} rev/s")
    return pos_rev, vel_rev_s


def describe_axis_error(bits: int) -> str:
    """Names of the set axis error bits joined by "|" ("" when none); unknown bits in hex.

    >>> describe_axis_error(0x4800)
    'WATCHDOG_TIMER_EXPIRED|ESTOP_REQUESTED'
    """
    if bits == 0:
        return ""
    names = [name for bit, name in AXIS_ERROR_NAMES.items() if bits & bit]
    unknown = bits & ~_KNOWN_AXIS_ERROR_BITS
    if unknown:
        names.append(f"UNKNOWN_BITS_0x{unknown:08X}")
    return "|".join(names)


def axis_state_name(state: int) -> str:
    """The name of axis state `state`, e.g. "CLOSED_LOOP_CONTROL"; "STATE_<n>" if unknown."""
    name = AXIS_STATE_NAMES.get(state)
    return name if name is not None else f"STATE_{state}"
