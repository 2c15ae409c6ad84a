"""CiA 301 frames of the CiA 402 driver, byte for byte, and the 402 state machine as a pure function."""

from __future__ import annotations

import pytest

from drivers.can_port import BadFrame
from drivers.cia402 import decode_tpdo_feedback, decode_tpdo_status, encode_rpdo
from drivers.cia402.frames import (
    decode_emcy,
    decode_heartbeat,
    decode_sdo_answer,
    describe_emcy,
    encode_heartbeat,
    encode_nmt,
    encode_sdo_download,
    encode_sdo_upload,
    encode_sync,
    pdo_mapping_entry,
)
from drivers.cia402.state import Goal, State402, decode_state, next_controlword


def frame_hex(msg: object) -> tuple[int, str]:
    return msg.arbitration_id, bytes(msg.data).hex(" ")  # type: ignore[attr-defined]


# ------------------------------------------------------------------------------------ CiA 301
def test_expedited_sdo_download_encodes_size_in_the_command_byte_and_pads_to_eight_bytes() -> None:
    # 0x20 download | (4 - n) << 2 | expedited 0x02 | size indicated 0x01: 4 bytes 0x23, 2 bytes 0x2B,
    # 1 byte 0x2F. Index little-endian, then subindex, then the value little-endian.
    assert frame_hex(encode_sdo_download(3, 0x1600, 1, (0x60400010).to_bytes(4, "little"))) == (
        0x603, "23 00 16 01 10 00 40 60")
    assert frame_hex(encode_sdo_download(3, 0x1017, 0, (100).to_bytes(2, "little"))) == (
        0x603, "2b 17 10 00 64 00 00 00")
    assert frame_hex(encode_sdo_download(3, 0x6060, 0, bytes([9]))) == (0x603, "2f 60 60 00 09 00 00 00")
    assert frame_hex(encode_sdo_download(127, 0x6060, 0, b"\x01\x02\x03")) == (0x67F, "27 60 60 00 01 02 03 00")


def test_sdo_download_of_more_than_four_bytes_is_refused() -> None:
    with pytest.raises(ValueError, match=r"1\.\.4 bytes"):
        encode_sdo_download(3, 0x1008, 0, b"12345")


def test_sdo_upload_request_is_command_0x40_with_the_index_and_four_zero_bytes() -> None:
    assert frame_hex(encode_sdo_upload(3, 0x6041, 0)) == (0x603, "40 41 60 00 00 00 00 00")


def test_sdo_answers_decode_acknowledge_expedited_upload_and_abort() -> None:
    ack = decode_sdo_answer(bytes.fromhex("60 00 16 01 00 00 00 00"))
    assert (ack.kind, ack.index, ack.subindex) == ("downloaded", 0x1600, 1)
    # 0x4B: upload response, expedited, size indicated, n = 4 - ((0x4B >> 2) & 3) = 2 bytes.
    up = decode_sdo_answer(bytes.fromhex("4b 41 60 00 40 02 00 00"))
    assert (up.kind, up.index, up.data) == ("uploaded", 0x6041, b"\x40\x02")
    abort = decode_sdo_answer(bytes.fromhex("80 60 60 00 30 00 09 06"))
    assert (abort.kind, abort.index, abort.abort_code) == ("aborted", 0x6060, 0x06090030)


def test_sdo_answers_of_the_wrong_length_or_a_segmented_upload_are_bad_frames() -> None:
    with pytest.raises(BadFrame):
        decode_sdo_answer(bytes.fromhex("60 00 16 01"))
    with pytest.raises(BadFrame, match="segmented"):
        decode_sdo_answer(bytes.fromhex("41 08 10 00 20 00 00 00"))  # 0x41: size given, not expedited


def test_nmt_sync_and_heartbeat_frames() -> None:
    assert frame_hex(encode_nmt(0x80, 3)) == (0x000, "80 03")  # enter pre-operational, node 3
    assert frame_hex(encode_nmt(0x01, 0)) == (0x000, "01 00")  # start all nodes
    assert frame_hex(encode_sync()) == (0x080, "")
    assert frame_hex(encode_heartbeat(127)) == (0x77F, "05")  # operational
    assert decode_heartbeat(b"\x7f") == 0x7F
    with pytest.raises(BadFrame):
        decode_heartbeat(b"\x05\x00")


def test_emcy_decodes_code_and_register_and_names_it() -> None:
    assert decode_emcy(bytes.fromhex("10 23 03 00 00 00 00 00")) == (0x2310, 0x03)
    assert describe_emcy(0x2310) == "continuous over current"
    assert describe_emcy(0x8130) == "life guard or heartbeat error"
    assert describe_emcy(0x4321) == "temperature"  # not in the table: canopen's class name
    with pytest.raises(BadFrame):
        decode_emcy(b"\x10\x23")


def test_pdo_mapping_entry_packs_index_subindex_and_bit_length() -> None:
    assert pdo_mapping_entry(0x606C, 0, 32) == 0x606C0020
    assert pdo_mapping_entry(0x6061, 0, 8) == 0x60610008


def test_rpdo_and_tpdo_layouts() -> None:
    # RPDO1: u16 controlword 0x000F, i32 target -652 = 0xFFFFFD74.
    assert frame_hex(encode_rpdo(3, 0x000F, -652)) == (0x203, "0f 00 74 fd ff ff")
    assert decode_tpdo_status(bytes.fromhex("37 02 09")) == (0x0237, 9)
    assert decode_tpdo_feedback(bytes.fromhex("00 08 00 00 74 fd ff ff")) == (2048, -652)
    with pytest.raises(BadFrame):
        decode_tpdo_feedback(bytes.fromhex("00 08 00 00 74 fd ff"))
    with pytest.raises(BadFrame):
        decode_tpdo_status(bytes.fromhex("37 02"))


# ------------------------------------------------------------------------------------ CiA 402
@pytest.mark.parametrize(("statusword", "state"), [
    (0x0000, State402.NOT_READY_TO_SWITCH_ON),
    (0x0240, State402.SWITCH_ON_DISABLED),
    (0x0231, State402.READY_TO_SWITCH_ON),
    (0x0233, State402.SWITCHED_ON),
    (0x0637, State402.OPERATION_ENABLED),  # bits 9 remote and 10 target reached do not matter
    (0x0217, State402.QUICK_STOP_ACTIVE),
    (0x021F, State402.FAULT_REACTION_ACTIVE),
    (0x0208, State402.FAULT),
    (0x0228, State402.FAULT),  # mask 0x4F ignores bit 5
    (0x0001, State402.UNKNOWN),  # bit 0 alone matches no state
])
def test_statuswords_decode_to_their_402_state(statusword: int, state: State402) -> None:
    assert decode_state(statusword) is state


@pytest.mark.parametrize(("state", "controlword"), [
    (State402.SWITCH_ON_DISABLED, 0x06),  # shutdown (transition 2)
    (State402.READY_TO_SWITCH_ON, 0x07),  # switch on (3)
    (State402.SWITCHED_ON, 0x0F),  # enable operation (4)
    (State402.OPERATION_ENABLED, 0x0F),  # hold
    (State402.QUICK_STOP_ACTIVE, 0x00),  # disable voltage first (12), never straight back to enabled
    (State402.NOT_READY_TO_SWITCH_ON, 0x00),
    (State402.FAULT_REACTION_ACTIVE, 0x00),
])
def test_toward_enabled_each_state_gets_the_one_command_of_its_next_transition(
    state: State402, controlword: int
) -> None:
    assert next_controlword(state, Goal.ENABLED, 0x00, fault_reset=False) == controlword


@pytest.mark.parametrize(("state", "controlword"), [
    (State402.OPERATION_ENABLED, 0x02),  # quick stop (11)
    (State402.QUICK_STOP_ACTIVE, 0x00),  # disable voltage (12)
    (State402.SWITCHED_ON, 0x00),
    (State402.READY_TO_SWITCH_ON, 0x00),
    (State402.SWITCH_ON_DISABLED, 0x00),
])
def test_toward_disabled_a_running_drive_quick_stops_then_disables_voltage(state: State402, controlword: int) -> None:
    assert next_controlword(state, Goal.DISABLED, 0x0F, fault_reset=False) == controlword


def test_fault_reset_is_a_rising_edge_of_bit_7_and_only_when_asked() -> None:
    assert next_controlword(State402.FAULT, Goal.ENABLED, 0x00, fault_reset=False) == 0x00
    assert next_controlword(State402.FAULT, Goal.ENABLED, 0x00, fault_reset=True) == 0x80
    # Bit 7 already high: drop it first, so that the next 0x80 is an edge again.
    assert next_controlword(State402.FAULT, Goal.ENABLED, 0x80, fault_reset=True) == 0x00
