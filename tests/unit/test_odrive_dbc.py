"""Every CANSimple message of both firmware codecs against its own DBC with cantools.

0.5.x against ODrive's DBC for 0.5.6 and 0.6.x against ODrive's DBC for 0.6.10 (both from the
`odrive-can` package, tests/odrive_dbcs.py). For each message: the DBC names the same id, the
same length, sender and signals (position, width, sign, float, scale), and both encode the
same sample values to the same bytes and decode them back alike. Hand-derived golden bytes
for the frames the driver uses are in test_odrive_frames.py and test_odrive06_frames.py.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from drivers.odrive import CODEC_05, CODEC_06, frames
from drivers.odrive.codec06 import AXIS_STATE_NAMES_06, ODRIVE_ERROR_NAMES, PROCEDURE_RESULT_NAMES, ODriveError
from drivers.odrive.messages import MessageSpec, Signal, decode_message, encode_message
from tests.odrive_dbcs import DBC_05, DBC_06

DBC_FILES = {"0.5": DBC_05, "0.6": DBC_06}
CODECS = {"0.5": CODEC_05, "0.6": CODEC_06}
NODE = 3  # a node other than 0, so that frame id != command id
SENDERS = {"host": ["Master"], "drive": [f"ODrive_Axis{NODE}"], "both": ["Master", f"ODrive_Axis{NODE}"]}


def _load(firmware: str) -> Any:
    return _parse(DBC_FILES[firmware])


@cache
def _parse(path: Path) -> Any:
    import cantools

    return cantools.database.load_file(str(path), strict=False)  # the 0.6.10 file needs strict=False


@pytest.fixture(scope="module", params=["0.5", "0.6"])
def firmware_and_dbc(request: pytest.FixtureRequest) -> tuple[str, Any]:
    return request.param, _load(request.param)


def _cases() -> list[tuple[str, MessageSpec]]:
    return [(fw, spec) for fw, codec in CODECS.items() for spec in codec.messages.values()]


def _sample(signal: Signal, k: int) -> float:
    """A value that fills most of the signal's bits, different per signal (k) and exact in float32."""
    if signal.kind == "float":
        return -1234.5 + 17.25 * k
    if signal.kind == "bool":
        return 1
    if signal.kind == "int":
        return round(-(1 << (signal.bits - 1)) + 3 + 7 * k) * signal.scale
    return ((1 << signal.bits) - 2 - k) % (1 << signal.bits)


def test_both_dbcs_have_the_expected_versions() -> None:
    assert _load("0.5").version == "0.5.6"
    assert _load("0.6").version == "0.6.10"


def test_each_codec_holds_exactly_the_messages_of_its_dbc(firmware_and_dbc: tuple[str, Any]) -> None:
    firmware, dbc = firmware_and_dbc
    codec = CODECS[firmware]
    dbc_ids = {m.frame_id & 0x1F for m in dbc.messages if m.frame_id >> 5 == NODE}
    assert dbc_ids == set(codec.messages)
    assert codec.dbc_version == dbc.version


@pytest.mark.parametrize(("firmware", "spec"), _cases(), ids=[f"{fw}-{s.name}" for fw, s in _cases()])
def test_every_message_matches_its_dbc_definition(firmware: str, spec: MessageSpec) -> None:
    dbc = _load(firmware)
    definition = dbc.get_message_by_frame_id(NODE << 5 | spec.cmd_id)
    assert definition.name == f"Axis{NODE}_{spec.name}"
    assert definition.length == spec.length
    assert not definition.is_extended_frame
    assert sorted(definition.senders) == SENDERS[spec.sender]
    dbc_signals = {s.name: s for s in definition.signals}
    assert set(dbc_signals) == set(spec.signal_names())
    for ours in spec.signals:
        theirs = dbc_signals[ours.name]
        assert (theirs.start, theirs.length, theirs.byte_order) == (ours.start_bit, ours.bits, "little_endian")
        assert theirs.is_float == (ours.kind == "float")
        assert theirs.is_signed == (ours.kind == "int")
        assert theirs.scale == ours.scale and theirs.offset == 0


@pytest.mark.parametrize(("firmware", "spec"), _cases(), ids=[f"{fw}-{s.name}" for fw, s in _cases()])
def test_every_message_encodes_and_decodes_like_cantools(firmware: str, spec: MessageSpec) -> None:
    dbc = _load(firmware)
    definition = dbc.get_message_by_frame_id(NODE << 5 | spec.cmd_id)
    values = {s.name: _sample(s, k) for k, s in enumerate(spec.signals)}
    ours = encode_message(spec, NODE, values)
    assert ours.arbitration_id == NODE << 5 | spec.cmd_id
    assert ours.dlc == spec.length and not ours.is_extended_id
    assert bytes(ours.data) == definition.encode(values, scaling=True, padding=False, strict=False)
    decoded = dbc.decode_message(ours.arbitration_id, bytes(ours.data), decode_choices=False)
    assert decoded == pytest.approx(values)
    assert decode_message(spec, bytes(ours.data)) == pytest.approx(values)


def test_estop_is_documented_for_0_5_but_absent_from_the_0_5_6_dbc() -> None:
    dbc = _load("0.5")
    with pytest.raises(KeyError):
        dbc.get_message_by_frame_id(NODE << 5 | frames.CMD_ESTOP)
    estop = _load("0.6").get_message_by_frame_id(NODE << 5 | frames.CMD_ESTOP)  # 0.6.10 has it: no payload
    assert (estop.name, estop.length, estop.signals) == (f"Axis{NODE}_Estop", 0, [])
    msg = frames.encode_estop(NODE)
    assert (msg.arbitration_id, msg.dlc) == (NODE << 5 | 0x02, 0)


# --- the frames the driver sends on both firmwares (fast paths) -------------------------------
SHARED = [
    (frames.encode_set_axis_state(NODE, frames.AxisState.CLOSED_LOOP_CONTROL), {"Axis_Requested_State": 8}),
    (frames.encode_set_controller_mode(NODE, frames.ControlMode.VELOCITY_CONTROL, frames.InputMode.PASSTHROUGH),
     {"Control_Mode": 2, "Input_Mode": 1}),
    (frames.encode_set_input_vel(NODE, -3.25, 0.5), {"Input_Vel": -3.25, "Input_Torque_FF": 0.5}),
    (frames.encode_set_limits(NODE, 3.1830988618379066, 10.0), {"Velocity_Limit": 3.1830988618379066,
                                                                  "Current_Limit": 10.0}),
]


@pytest.mark.parametrize("firmware", ["0.5", "0.6"])
@pytest.mark.parametrize(("msg", "expected"), SHARED, ids=["Set_Axis_State", "Set_Controller_Mode",
                                                          "Set_Input_Vel", "Set_Limits"])
def test_frames_sent_before_the_firmware_is_known_decode_alike_with_both_dbcs(
    firmware: str, msg: Any, expected: Mapping[str, float]
) -> None:
    dbc = _load(firmware)
    assert msg.dlc == dbc.get_message_by_frame_id(msg.arbitration_id).length
    decoded = dbc.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
    assert decoded == pytest.approx(expected, rel=1e-7)  # float32 of the limit


@pytest.mark.parametrize("firmware", ["0.5", "0.6"])
def test_the_shared_command_ids_name_the_same_message_in_both_dbcs(firmware: str) -> None:
    old, new = _load("0.5"), _load("0.6")
    for cmd in frames.SAME_MEANING_CMDS - {frames.CMD_GET_VERSION, frames.CMD_ESTOP, frames.CMD_CLEAR_ERRORS}:
        a = old.get_message_by_frame_id(NODE << 5 | cmd)
        b = new.get_message_by_frame_id(NODE << 5 | cmd)
        assert a.name == b.name and a.length == b.length
        assert [(s.name, s.start, s.length) for s in a.signals] == [(s.name, s.start, s.length) for s in b.signals]


def test_0_6_clear_errors_with_identify_0_is_what_the_driver_sends_before_detection() -> None:
    dbc = _load("0.6")
    msg = CODEC_06.encode_clear_errors(NODE)
    assert (msg.arbitration_id, bytes(msg.data), msg.dlc) == (NODE << 5 | 0x18, b"\x00", 1)
    assert dbc.decode_message(msg.arbitration_id, bytes(msg.data)) == {"Identify": 0}
    old = CODEC_05.encode_clear_errors(NODE)  # the 0.5.6 DBC: no payload
    assert (bytes(old.data), old.dlc) == (b"", _load("0.5").get_message_by_frame_id(old.arbitration_id).length)


# --- value tables -------------------------------------------------------------------------
def _choices(dbc: Any, message: str, signal: str) -> dict[int, str]:
    sig = dbc.get_message_by_name(f"Axis0_{message}").get_signal_by_name(signal)
    return {int(k): str(v) for k, v in sig.choices.items()}


def test_odrive_error_names_are_the_0_6_10_value_table_plus_one_newer_bit() -> None:
    dbc = _load("0.6")
    for message, signal in (("Heartbeat", "Axis_Error"), ("Get_Error", "Active_Errors"),
                            ("Get_Error", "Disarm_Reason")):
        table = _choices(dbc, message, signal)
        table.pop(0)  # NONE
        assert table == {b: n for b, n in ODRIVE_ERROR_NAMES.items() if b != ODriveError.REQUESTED_CURRENT_TOO_HIGH}
    assert ODRIVE_ERROR_NAMES[0x0100_0000] == "WATCHDOG_TIMER_EXPIRED"
    assert ODRIVE_ERROR_NAMES[0x0200_0000] == "ESTOP_REQUESTED"


def test_procedure_results_and_axis_states_of_0_6_match_the_dbc() -> None:
    dbc = _load("0.6")
    assert _choices(dbc, "Heartbeat", "Procedure_Result") == {k: v for k, v in PROCEDURE_RESULT_NAMES.items()
                                                              if k <= 15}
    assert _choices(dbc, "Heartbeat", "Axis_State") == {k: v for k, v in AXIS_STATE_NAMES_06.items() if k <= 14}
    assert _choices(dbc, "Reboot", "Action") == {0: "reboot", 1: "save_configuration", 2: "erase_configuration",
                                                 3: "enter_dfu_mode"}


def test_the_0_5_codec_error_names_are_the_0_5_6_value_table() -> None:
    table = _choices(_load("0.5"), "Heartbeat", "Axis_Error")
    table.pop(0)
    assert table == dict(CODEC_05.error_names)


def test_heartbeats_encoded_by_each_dbc_decode_with_that_firmwares_codec() -> None:
    old = _load("0.5").encode_message("Axis3_Heartbeat", {
        "Axis_Error": 0x4800, "Axis_State": 8, "Motor_Error_Flag": 1, "Encoder_Error_Flag": 0,
        "Controller_Error_Flag": 1, "Trajectory_Done_Flag": 1})
    hb = CODEC_05.decode_heartbeat(old)
    assert (hb.axis_error, hb.axis_state, hb.procedure_result, hb.trajectory_done, hb.error_flags) == (
        0x4800, 8, None, True, 0b101)
    new = _load("0.6").encode_message("Axis3_Heartbeat", {
        "Axis_Error": 0x0100_0020, "Axis_State": 1, "Procedure_Result": 3, "Trajectory_Done_Flag": 1})
    hb = CODEC_06.decode_heartbeat(new)
    assert (hb.axis_error, hb.axis_state, hb.procedure_result, hb.trajectory_done, hb.error_flags) == (
        0x0100_0020, 1, 3, True, 0)
