"""ODrive CANSimple frames whose meaning is the same on firmware 0.5.x and 0.6.x (pure encode/decode).

Protocol facts (ODrive's DBCs for 0.5.6 and 0.6.10, as the `odrive-can` package ships them, and
docs/drives.md §1): arbitration id = node_id << 5 | cmd_id on 11-bit ids, all
values little-endian. The drive sends Heartbeat (0x01, every 100 ms by default) and
Get_Encoder_Estimates (0x09, every 10 ms by default) cyclically.

What differs between the firmwares (heartbeat tail, error bits, Clear_Errors payload,
Get_Version, Get_Error, endpoint access, ...) lives in `codec05` and `codec06`;
`SAME_MEANING_CMDS` lists the command ids a host may send before it knows the firmware.

Units: the drive speaks motor turns (rev, rev/s). The functions here are pure (no bus): they
build or parse one frame. Set_Input_Vel and Get_Encoder_Estimates run every control cycle, so
they use precompiled `struct` layouts (checked against both DBCs in the tests).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Final, Literal, Protocol

import can

from drivers.can_frame import data_frame
from drivers.can_port import BadFrame
from drivers.odrive.messages import MAX_NODE_ID, MessageSpec, arbitration_id, frame

__all__ = [
    "AXIS_STATE_NAMES",
    "CMD_CLEAR_ERRORS",
    "CMD_ESTOP",
    "CMD_GET_BUS_VOLTAGE_CURRENT",
    "CMD_GET_ENCODER_ERROR",
    "CMD_GET_ENCODER_ESTIMATES",
    "CMD_GET_MOTOR_ERROR",
    "CMD_GET_VERSION",
    "CMD_HEARTBEAT",
    "CMD_REBOOT",
    "CMD_SET_AXIS_STATE",
    "CMD_SET_CONTROLLER_MODE",
    "CMD_SET_INPUT_VEL",
    "CMD_SET_LIMITS",
    "MAX_NODE_ID",
    "SAME_MEANING_CMDS",
    "AxisState",
    "BadFrame",
    "Codec",
    "ControlMode",
    "Firmware",
    "Heartbeat",
    "InputMode",
    "arbitration_id",
    "axis_state_name",
    "decode_bus_voltage_v",
    "decode_encoder_estimates",
    "decode_heartbeat",
    "describe_bits",
    "encode_estop",
    "encode_set_axis_state",
    "encode_set_controller_mode",
    "encode_set_input_vel",
    "encode_set_input_vel_on",
    "encode_set_limits",
    "frame",
    "split_arbitration_id",
]

Firmware = Literal["0.5", "0.6"]

# --- command ids (low 5 bits of the arbitration id) -------------------------------------------
CMD_GET_VERSION: Final = 0x00  # 0.6: drive -> host version reply; 0.5: CANopen NMT id, ignored
CMD_HEARTBEAT: Final = 0x01  # drive -> host, u32 axis_error, u8 axis_state, 3 firmware-specific bytes
CMD_ESTOP: Final = 0x02  # host -> drive, no payload
CMD_GET_MOTOR_ERROR: Final = 0x03  # 0.5: Get_Motor_Error; 0.6: Get_Error
CMD_GET_ENCODER_ERROR: Final = 0x04  # 0.5: Get_Encoder_Error; 0.6: RxSdo
CMD_SET_AXIS_STATE: Final = 0x07  # host -> drive, u32 requested state
CMD_GET_ENCODER_ESTIMATES: Final = 0x09  # drive -> host, f32 pos [rev], f32 vel [rev/s]
CMD_SET_CONTROLLER_MODE: Final = 0x0B  # host -> drive, u32 control_mode, u32 input_mode
CMD_SET_INPUT_VEL: Final = 0x0D  # host -> drive, f32 vel [rev/s], f32 torque_ff [Nm]
CMD_SET_LIMITS: Final = 0x0F  # host -> drive, f32 vel_limit [rev/s], f32 current_limit [A]
CMD_REBOOT: Final = 0x16  # 0.5: reboots, payload ignored; 0.6: u8 action (0 reboot, 1 save, ...)
CMD_GET_BUS_VOLTAGE_CURRENT: Final = 0x17  # a request; drive -> host f32 bus voltage [V], f32 bus current [A]
CMD_CLEAR_ERRORS: Final = 0x18  # host -> drive; 0.5: no payload (any payload ignored); 0.6: u8 identify

SAME_MEANING_CMDS: Final = frozenset({
    CMD_GET_VERSION,  # a request: 0.6 answers, 0.5 ignores it (only feeds its watchdog); never to node 0 on CANopen
    CMD_ESTOP,
    CMD_SET_AXIS_STATE,
    CMD_SET_CONTROLLER_MODE,
    0x0C, 0x0E,  # Set_Input_Pos, Set_Input_Torque
    CMD_SET_INPUT_VEL,
    CMD_SET_LIMITS,
    0x11, 0x12, 0x13,  # Set_Traj_Vel_Limit, Set_Traj_Accel_Limits, Set_Traj_Inertia
    CMD_GET_BUS_VOLTAGE_CURRENT,  # a request, answered alike by 0.5.6 and 0.6.10 (both DBCs)
    CMD_CLEAR_ERRORS,  # as the 0.6 one-byte form with identify 0: 0.5 ignores the payload
    0x1A, 0x1B,  # Set_Pos_Gain, Set_Vel_Gains
})
"""Host -> drive command ids that mean the same on 0.5.x and 0.6.x (doc §7; 0.5.5+ for the limits).

Anything else (0x003 Get_Error vs Get_Motor_Error, 0x004 RxSdo, 0x006 Address vs
Set_Axis_Node_ID, 0x016 Reboot with action, 0x019 float turns vs int32 counts, 0x01C, 0x01D,
...) is sent only with the codec of the firmware the drive runs.
"""


class AxisState(IntEnum):
    """Axis states of the 0.5.6 DBC (Axis_State / Axis_Requested_State); 0.6 adds 5, 14, 15, 16."""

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
    """Controller control modes (the same value table in both DBCs)."""

    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(IntEnum):
    """Controller input modes (the same value table in both DBCs)."""

    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7
    TUNING = 8


AXIS_STATE_NAMES: Final[dict[int, str]] = {state.value: state.name for state in AxisState}


@dataclass(init=False, frozen=True, slots=True)
class Heartbeat:
    """One decoded Heartbeat (0x01).

    axis_error: 0.5: the axis error bits (AxisError); 0.6: active_errors | disarm_reason (ODriveError).
    procedure_result: 0.6 only (None on 0.5): the result of the last procedure (0 SUCCESS, 1 BUSY, ...).
    trajectory_done: 0.5 byte 7 bit 7, 0.6 byte 6 bit 0.
    error_flags: 0.5 only: bit 0 motor, bit 1 encoder, bit 2 controller error flag (0 on 0.6).
    """

    axis_error: int
    axis_state: int
    procedure_result: int | None
    trajectory_done: bool
    error_flags: int = 0

    def __init__(self, axis_error: int, axis_state: int, procedure_result: int | None, trajectory_done: bool,
                 error_flags: int = 0) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        object.__setattr__(self, "axis_error", axis_error)
        object.__setattr__(self, "axis_state", axis_state)
        object.__setattr__(self, "procedure_result", procedure_result)
        object.__setattr__(self, "trajectory_done", trajectory_done)
        object.__setattr__(self, "error_flags", error_flags)


class Codec(Protocol):
    """What differs between the firmwares, as pure functions: `codec05.CODEC_05`, `codec06.CODEC_06`."""

    @property
    def firmware(self) -> Firmware: ...

    @property
    def dbc_version(self) -> str: ...

    @property
    def messages(self) -> Mapping[int, MessageSpec]: ...

    @property
    def error_names(self) -> Mapping[int, str]: ...

    @property
    def watchdog_error(self) -> int: ...

    @property
    def estop_error(self) -> int: ...

    def decode_heartbeat(self, data: bytes | bytearray) -> Heartbeat: ...

    def describe_error(self, bits: int) -> str: ...

    def state_name(self, state: int) -> str: ...

    def encode_clear_errors(self, node_id: int) -> can.Message: ...


# --- frame layouts (precompiled; all little-endian, 8-byte frames where the DBC says 8) -------
_U32_PAD4 = struct.Struct("<I4x")  # Set_Axis_State: u32 + 4 unused bytes (DBC length 8)
_U32_U32 = struct.Struct("<II")  # Set_Controller_Mode
_F32_F32 = struct.Struct("<ff")  # Set_Input_Vel, Set_Limits, Get_Encoder_Estimates
_HEARTBEAT_HEAD = struct.Struct("<IB3x")  # u32 axis_error, u8 axis_state; bytes 5-7 differ by firmware

_FLOAT32_MAX = 3.4028234663852886e38
_EMPTY = b""


def split_arbitration_id(can_id: int) -> tuple[int, int]:
    """(node_id, cmd_id) of an 11-bit CANSimple id."""
    return can_id >> 5, can_id & 0x1F


def _check_f32(name: str, value: float) -> None:
    if not math.isfinite(value) or abs(value) > _FLOAT32_MAX:
        raise ValueError(f"{name} must be a finite float32, got {value!r}")


def encode_set_axis_state(node_id: int, state: int) -> can.Message:
    """Set_Axis_State (0x07): request axis state `state` (e.g. AxisState.CLOSED_LOOP_CONTROL)."""
    return frame(node_id, CMD_SET_AXIS_STATE, _U32_PAD4.pack(state))


def encode_set_controller_mode(node_id: int, control_mode: int, input_mode: int) -> can.Message:
    """Set_Controller_Mode (0x0B): u32 control_mode in bytes 0-3, u32 input_mode in bytes 4-7."""
    return frame(node_id, CMD_SET_CONTROLLER_MODE, _U32_U32.pack(control_mode, input_mode))


def encode_set_input_vel(node_id: int, vel_rev_s: float, torque_ff_nm: float = 0.0) -> can.Message:
    """Set_Input_Vel (0x0D): motor speed [rev/s] and torque feed-forward [Nm], both f32.

    Raises ValueError for a non-finite or out-of-float32-range value (never send NaN to a motor).
    """
    _check_f32("vel_rev_s", vel_rev_s)
    _check_f32("torque_ff_nm", torque_ff_nm)
    return frame(node_id, CMD_SET_INPUT_VEL, _F32_F32.pack(vel_rev_s, torque_ff_nm))


def encode_set_input_vel_on(can_id: int, vel_rev_s: float) -> can.Message:
    """encode_set_input_vel(node, vel_rev_s) on its precomputed id `can_id` (the driver's frame of
    every cycle: no id arithmetic, torque feed-forward 0). Raises ValueError as that does."""
    if not -_FLOAT32_MAX <= vel_rev_s <= _FLOAT32_MAX:  # _check_f32's test in one comparison (NaN fails it too)
        _check_f32("vel_rev_s", vel_rev_s)  # raises
    return data_frame(can_id, _F32_F32.pack(vel_rev_s, 0.0))


def encode_estop(node_id: int) -> can.Message:
    """Estop (0x02): no payload; the axis goes IDLE with ESTOP_REQUESTED (0.5: 0x4000, 0.6: 0x02000000)."""
    return frame(node_id, CMD_ESTOP, _EMPTY)


def encode_set_limits(node_id: int, vel_limit_rev_s: float, current_limit_a: float) -> can.Message:
    """Set_Limits (0x0F): f32 velocity limit [motor rev/s] in bytes 0-3, f32 current limit [A] in 4-7."""
    _check_f32("vel_limit_rev_s", vel_limit_rev_s)
    _check_f32("current_limit_a", current_limit_a)
    return frame(node_id, CMD_SET_LIMITS, _F32_F32.pack(vel_limit_rev_s, current_limit_a))


def decode_heartbeat(data: bytes | bytearray) -> tuple[int, int]:
    """(axis_error bits, axis_state) of a Heartbeat (0x01) payload; BadFrame unless 8 bytes.

    Bytes 0-4 are laid out alike on both firmwares; what the bits mean is the codec's business.
    """
    if len(data) != 8:
        raise BadFrame(f"heartbeat has {len(data)} bytes, expected 8")
    axis_error, axis_state = _HEARTBEAT_HEAD.unpack(data)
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


def decode_bus_voltage_v(data: bytes | bytearray) -> float | None:
    """The bus voltage [V] of a Get_Bus_Voltage_Current (0x17) reply; None unless 8 bytes and finite."""
    if len(data) != _F32_F32.size:
        return None
    volts, _current_a = _F32_F32.unpack(data)
    return volts if math.isfinite(volts) else None


def axis_state_name(state: int) -> str:
    """The name of axis state `state`, e.g. "CLOSED_LOOP_CONTROL"; "STATE_<n>" if unknown."""
    name = AXIS_STATE_NAMES.get(state)
    return name if name is not None else f"STATE_{state}"


def describe_bits(bits: int, names: Mapping[int, str]) -> str:
    """Names of the set bits joined by "|", lowest first ("" when none); unknown bits in hex."""
    if bits == 0:
        return ""
    found = [name for bit, name in sorted(names.items()) if bits & bit]
    unknown = bits & ~sum(names)
    if unknown:
        found.append(f"UNKNOWN_BITS_0x{unknown:08X}")
    return "|".join(found)

