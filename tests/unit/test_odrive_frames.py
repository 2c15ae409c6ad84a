"""ODrive CANSimple frames: golden bytes derived by hand with struct, and ODrive's own DBC."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest

from drivers import odrive
from drivers.can_port import BadFrame
from tests.odrive_dbcs import DBC_05


@pytest.fixture(scope="module")
def dbc() -> Any:
    import cantools

    return cantools.database.load_file(str(DBC_05))  # ODrive's own, from the odrive-can package


# --- golden frames ---------------------------------------------------------------------------


def test_set_input_vel_node_3_at_1_5_rev_s_is_id_0x06d_with_two_little_endian_floats() -> None:
    msg = odrive.encode_set_input_vel(3, 1.5)
    assert msg.arbitration_id == 0x06D  # 3 << 5 | 0x0D = 96 + 13 = 109
    assert bytes(msg.data) == struct.pack("<ff", 1.5, 0.0)  # 00 00 c0 3f 00 00 00 00
    assert msg.dlc == 8
    assert not msg.is_extended_id


def test_set_input_vel_carries_the_torque_feed_forward_in_bytes_4_to_7() -> None:
    msg = odrive.encode_set_input_vel(0, -2.25, torque_ff_nm=0.5)
    assert msg.arbitration_id == 0x00D  # 0 << 5 | 0x0D
    assert bytes(msg.data) == struct.pack("<ff", -2.25, 0.5)


def test_set_axis_state_closed_loop_is_u32_8_padded_to_eight_bytes() -> None:
    msg = odrive.encode_set_axis_state(1, odrive.AxisState.CLOSED_LOOP_CONTROL)
    assert msg.arbitration_id == 0x027  # 1 << 5 | 0x07 = 39
    assert bytes(msg.data) == struct.pack("<I", 8) + bytes(4)  # DBC length 8, signal in bytes 0-3
    assert msg.dlc == 8


def test_set_controller_mode_velocity_passthrough_is_two_u32() -> None:
    msg = odrive.encode_set_controller_mode(2, odrive.ControlMode.VELOCITY_CONTROL, odrive.InputMode.PASSTHROUGH)
    assert msg.arbitration_id == 0x04B  # 2 << 5 | 0x0B = 75
    assert bytes(msg.data) == struct.pack("<II", 2, 1)


def test_clear_errors_and_estop_have_no_payload() -> None:
    clear = odrive.encode_clear_errors(5)
    estop = odrive.encode_estop(5)
    assert clear.arbitration_id == 0x0B8  # 5 << 5 | 0x18 = 160 + 24 = 184
    assert estop.arbitration_id == 0x0A2  # 5 << 5 | 0x02 = 162
    assert (clear.dlc, bytes(clear.data)) == (0, b"")
    assert (estop.dlc, bytes(estop.data)) == (0, b"")


def test_set_limits_packs_velocity_limit_then_current_limit() -> None:
    msg = odrive.encode_set_limits(63, 40.0, 12.5)
    assert msg.arbitration_id == 0x7EF  # 63 << 5 | 0x0F = 2016 + 15 = 2031, the highest node
    assert bytes(msg.data) == struct.pack("<ff", 40.0, 12.5)


def test_node_ids_outside_0_to_63_are_refused() -> None:
    with pytest.raises(ValueError):
        odrive.encode_set_input_vel(64, 0.0)
    with pytest.raises(ValueError):
        odrive.encode_clear_errors(-1)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e39])
def test_non_finite_or_out_of_float32_speeds_are_never_encoded(bad: float) -> None:
    with pytest.raises(ValueError):
        odrive.encode_set_input_vel(0, bad)
    with pytest.raises(ValueError):
        odrive.encode_set_input_vel(0, 0.0, torque_ff_nm=bad)


def test_split_arbitration_id_inverts_arbitration_id() -> None:
    assert odrive.split_arbitration_id(0x06D) == (3, 0x0D)  # 0x6D = 0b011_01101
    assert odrive.arbitration_id(3, 0x0D) == 0x06D


# --- decoding --------------------------------------------------------------------------------


def test_heartbeat_decodes_error_bits_and_state_from_bytes_0_to_4() -> None:
    data = struct.pack("<IB3x", 0x00000800, 1)
    assert odrive.decode_heartbeat(data) == (0x800, 1)


def test_heartbeat_ignores_the_flag_bytes_5_to_7() -> None:
    data = struct.pack("<IBBBB", 0, 8, 1, 1, 0x81)
    assert odrive.decode_heartbeat(data) == (0, 8)


@pytest.mark.parametrize("length", [0, 5, 7, 9])
def test_heartbeat_of_wrong_length_is_a_bad_frame(length: int) -> None:
    with pytest.raises(BadFrame):
        odrive.decode_heartbeat(bytes(length))


def test_encoder_estimates_decode_two_float32() -> None:
    assert odrive.decode_encoder_estimates(struct.pack("<ff", 12.25, -3.5)) == (12.25, -3.5)


@pytest.mark.parametrize(
    "data",
    [
        struct.pack("<ff", math.nan, 0.0),
        struct.pack("<ff", 0.0, math.nan),
        struct.pack("<ff", math.inf, 0.0),
        struct.pack("<ff", 0.0, -math.inf),
        struct.pack("<f", 1.0),  # 4 bytes
        struct.pack("<ff", 1.0, 2.0) + b"\x00",  # 9 bytes
    ],
)
def test_encoder_estimates_with_nan_inf_or_wrong_length_are_bad_frames(data: bytes) -> None:
    with pytest.raises(BadFrame):
        odrive.decode_encoder_estimates(data)


def test_describe_axis_error_names_each_set_bit_and_reports_unknown_bits_in_hex() -> None:
    assert odrive.describe_axis_error(0) == ""
    assert odrive.describe_axis_error(0x800) == "WATCHDOG_TIMER_EXPIRED"
    # 0x4041 = ESTOP_REQUESTED (0x4000) | MOTOR_FAILED (0x40) | INVALID_STATE (0x1), lowest first
    assert odrive.describe_axis_error(0x4041) == "INVALID_STATE|MOTOR_FAILED|ESTOP_REQUESTED"
    # 0x01000000 is the 0.6.x watchdog bit; 0.5.x defines no axis error there
    assert odrive.describe_axis_error(0x01000800) == "WATCHDOG_TIMER_EXPIRED|UNKNOWN_BITS_0x01000000"


# --- against ODrive's DBC ----------------------------------------------------------------------


def _dbc_message(dbc: Any, node_id: int, cmd_id: int) -> Any:
    return dbc.get_message_by_frame_id(odrive.arbitration_id(node_id, cmd_id))


@pytest.mark.parametrize(
    ("msg", "dbc_name", "expected"),
    [
        (odrive.encode_set_axis_state(3, odrive.AxisState.CLOSED_LOOP_CONTROL), "Axis3_Set_Axis_State",
         {"Axis_Requested_State": 8}),
        (odrive.encode_set_axis_state(3, odrive.AxisState.IDLE), "Axis3_Set_Axis_State",
         {"Axis_Requested_State": 1}),
        (odrive.encode_set_controller_mode(3, odrive.ControlMode.VELOCITY_CONTROL, odrive.InputMode.PASSTHROUGH),
         "Axis3_Set_Controller_Mode", {"Control_Mode": 2, "Input_Mode": 1}),
        (odrive.encode_set_input_vel(3, 1.5, 0.25), "Axis3_Set_Input_Vel",
         {"Input_Vel": 1.5, "Input_Torque_FF": 0.25}),
        (odrive.encode_set_input_vel(3, 0.0), "Axis3_Set_Input_Vel", {"Input_Vel": 0.0, "Input_Torque_FF": 0.0}),
        (odrive.encode_set_limits(3, 40.0, 12.5), "Axis3_Set_Limits",
         {"Velocity_Limit": 40.0, "Current_Limit": 12.5}),
        (odrive.encode_clear_errors(3), "Axis3_Clear_Errors", {}),
    ],
)
def test_every_frame_the_driver_sends_decodes_with_the_dbc(
    dbc: Any, msg: Any, dbc_name: str, expected: dict[str, float]
) -> None:
    definition = dbc.get_message_by_frame_id(msg.arbitration_id)
    assert definition.name == dbc_name
    assert msg.dlc == definition.length
    decoded = dbc.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
    assert decoded == expected
    # and the DBC encodes the same bytes (values exact in float32, so no rounding differs)
    assert definition.encode(expected) == bytes(msg.data)


def test_estop_is_not_in_the_dbc_so_its_id_collides_with_nothing(dbc: Any) -> None:
    # The 0.5.6 DBC omits Estop (cmd 0x02); make sure no other message uses its id.
    with pytest.raises(KeyError):
        dbc.get_message_by_frame_id(odrive.encode_estop(3).arbitration_id)


def test_heartbeat_encoded_by_the_dbc_decodes_to_the_same_error_and_state(dbc: Any) -> None:
    data = dbc.encode_message(
        "Axis3_Heartbeat",
        {"Axis_Error": 0x4800, "Axis_State": 8, "Motor_Error_Flag": 1, "Encoder_Error_Flag": 0,
         "Controller_Error_Flag": 1, "Trajectory_Done_Flag": 1},
    )
    assert _dbc_message(dbc, 3, odrive.CMD_HEARTBEAT).name == "Axis3_Heartbeat"
    assert odrive.decode_heartbeat(data) == (0x4800, 8)


def test_encoder_estimates_encoded_by_the_dbc_decode_to_the_same_floats(dbc: Any) -> None:
    data = dbc.encode_message("Axis3_Get_Encoder_Estimates", {"Pos_Estimate": 100000.0, "Vel_Estimate": -7.75})
    assert _dbc_message(dbc, 3, odrive.CMD_GET_ENCODER_ESTIMATES).length == 8
    assert odrive.decode_encoder_estimates(data) == (100000.0, -7.75)


def test_axis_error_names_match_the_dbc_value_table(dbc: Any) -> None:
    signal = dbc.get_message_by_name("Axis0_Heartbeat").get_signal_by_name("Axis_Error")
    dbc_names = {int(bit): str(name) for bit, name in signal.choices.items() if bit != 0}
    assert dbc_names == odrive.AXIS_ERROR_NAMES


def test_axis_state_and_mode_names_match_the_dbc_value_tables(dbc: Any) -> None:
    state = dbc.get_message_by_name("Axis0_Heartbeat").get_signal_by_name("Axis_State")
    assert {int(k): str(v) for k, v in state.choices.items()} == odrive.AXIS_STATE_NAMES
    mode_msg = dbc.get_message_by_name("Axis0_Set_Controller_Mode")
    control = {int(k): str(v) for k, v in mode_msg.get_signal_by_name("Control_Mode").choices.items()}
    inputs = {int(k): str(v) for k, v in mode_msg.get_signal_by_name("Input_Mode").choices.items()}
    assert control == {m.value: m.name for m in odrive.ControlMode}
    assert inputs == {m.value: m.name for m in odrive.InputMode}


def test_command_ids_match_the_dbc_frame_ids_of_axis_0(dbc: Any) -> None:
    # Axis 0 frame id == command id, so the DBC names each command id directly.
    names = {
        odrive.CMD_HEARTBEAT: "Axis0_Heartbeat",
        odrive.CMD_SET_AXIS_STATE: "Axis0_Set_Axis_State",
        odrive.CMD_GET_ENCODER_ESTIMATES: "Axis0_Get_Encoder_Estimates",
        odrive.CMD_SET_CONTROLLER_MODE: "Axis0_Set_Controller_Mode",
        odrive.CMD_SET_INPUT_VEL: "Axis0_Set_Input_Vel",
        odrive.CMD_SET_LIMITS: "Axis0_Set_Limits",
        odrive.CMD_CLEAR_ERRORS: "Axis0_Clear_Errors",
        odrive.CMD_REBOOT: "Axis0_Reboot",
    }
    for cmd_id, name in names.items():
        assert dbc.get_message_by_frame_id(cmd_id).name == name
