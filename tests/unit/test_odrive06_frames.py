"""ODrive 0.6 frames: golden bytes derived by hand from the 0.6.10 DBC layout (no cantools needed)."""

from __future__ import annotations

import struct

import pytest

from drivers.can_port import BadFrame
from drivers.odrive import CODEC_05, CODEC_06, codec_for
from drivers.odrive.codec06 import (
    RebootAction,
    decode_get_error,
    decode_tx_sdo,
    decode_version,
    describe_odrive_error,
    encode_reboot,
    encode_rx_sdo_read,
    encode_rx_sdo_write,
)
from drivers.odrive.messages import request_frame


def test_a_captured_idle_0_6_heartbeat_decodes_as_idle_success_trajectory_done() -> None:
    # Third-party capture of a 0.6.11 Micro at idle (doc §3): 00 00 00 00 01 00 01 00.
    hb = CODEC_06.decode_heartbeat(bytes.fromhex("0000000001000100"))
    assert (hb.axis_error, hb.axis_state, hb.procedure_result, hb.trajectory_done) == (0, 1, 0, True)


def test_a_0_6_heartbeat_carries_error_bits_state_and_procedure_result_in_bytes_0_to_5() -> None:
    # WATCHDOG_TIMER_EXPIRED (0x01000000) | DRV_FAULT (0x20), IDLE (1), DISARMED (3), trajectory done.
    data = struct.pack("<IBBBB", 0x0100_0020, 1, 3, 1, 0)
    assert data == bytes.fromhex("2000000101030100")
    hb = CODEC_06.decode_heartbeat(data)
    assert (hb.axis_error, hb.axis_state, hb.procedure_result) == (0x0100_0020, 1, 3)
    assert CODEC_06.describe_error(hb.axis_error) == "DRV_FAULT|WATCHDOG_TIMER_EXPIRED"


def test_the_same_bytes_mean_other_things_to_the_0_5_codec() -> None:
    data = bytes.fromhex("0048000008010081")  # 0.5: error 0x4800, closed loop, motor flag, ctrl flag + traj done
    old = CODEC_05.decode_heartbeat(data)
    assert (old.axis_error, old.axis_state, old.error_flags, old.trajectory_done) == (0x4800, 8, 0b101, True)
    assert CODEC_05.describe_error(0x4800) == "WATCHDOG_TIMER_EXPIRED|ESTOP_REQUESTED"
    assert CODEC_06.describe_error(0x4800) == "DC_BUS_OVER_REGEN_CURRENT|INVERTER_OVER_TEMP"  # 0x800, 0x4000 on 0.6


@pytest.mark.parametrize("length", [0, 7, 9])
def test_heartbeats_of_the_wrong_length_are_bad_frames_for_both_codecs(length: int) -> None:
    for codec in (CODEC_05, CODEC_06):
        with pytest.raises(BadFrame):
            codec.decode_heartbeat(bytes(length))


def test_get_version_reply_names_product_hardware_and_firmware() -> None:
    # protocol 2, hw 5.2.0 (S1), fw 0.6.10, released
    info = decode_version(bytes([2, 5, 2, 0, 0, 6, 10, 0]))
    assert (info.product, info.hw_version, info.fw_version) == ("ODrive S1", "5.2.0", "0.6.10")
    assert info.describe() == "ODrive S1 (hardware 5.2.0), firmware 0.6.10"
    assert decode_version(bytes([2, 4, 4, 58, 0, 6, 11, 1])).describe() == (
        "ODrive Pro (hardware 4.4.58), firmware 0.6.11-dev")
    assert decode_version(bytes([2, 6, 1, 0, 0, 6, 9, 0])).product == "ODrive Micro"
    assert decode_version(bytes([2, 9, 0, 0, 0, 6, 9, 0])).product == "ODrive (product line 9)"
    with pytest.raises(BadFrame):
        decode_version(b"")  # an empty frame on the id is a request, not a reply


def test_get_error_reply_is_active_errors_then_disarm_reason() -> None:
    assert decode_get_error(struct.pack("<II", 0x20, 0x0200_0020)) == (0x20, 0x0200_0020)
    assert describe_odrive_error(0x0200_0020) == "DRV_FAULT|ESTOP_REQUESTED"
    with pytest.raises(BadFrame):
        decode_get_error(bytes(4))


def test_clear_errors_of_0_6_carries_the_identify_byte() -> None:
    msg = CODEC_06.encode_clear_errors(1)
    assert (msg.arbitration_id, bytes(msg.data)) == (0x038, b"\x00")  # 1 << 5 | 0x18
    from drivers.odrive.codec06 import encode_clear_errors

    assert bytes(encode_clear_errors(1, identify=True).data) == b"\x01"
    assert bytes(CODEC_05.encode_clear_errors(1).data) == b""


def test_reboot_carries_its_action_byte() -> None:
    msg = encode_reboot(2, RebootAction.SAVE_CONFIGURATION)
    assert (msg.arbitration_id, bytes(msg.data)) == (0x056, b"\x01")  # 2 << 5 | 0x16
    with pytest.raises(ValueError):
        encode_reboot(2, 7)  # type: ignore[arg-type]


def test_rx_sdo_read_and_write_frames_as_odrive_sends_them() -> None:
    read = encode_rx_sdo_read(3, 0x0123)
    assert (read.arbitration_id, bytes(read.data)) == (0x064, bytes([0, 0x23, 0x01, 0]))  # 3 << 5 | 0x04
    write = encode_rx_sdo_write(3, 0x0123, "f", 0.25)
    assert bytes(write.data) == bytes([1, 0x23, 0x01, 0]) + struct.pack("<f", 0.25)
    flag = encode_rx_sdo_write(3, 7, "?", True)
    assert bytes(flag.data) == bytes([1, 7, 0, 0, 1]) and flag.dlc == 5
    with pytest.raises(ValueError):
        encode_rx_sdo_write(3, 7, "q", 1)  # 8 bytes do not fit one classic frame


def test_tx_sdo_reply_splits_endpoint_id_and_value() -> None:
    assert decode_tx_sdo(bytes([0, 0x23, 0x01, 0]) + struct.pack("<f", 0.25)) == (0x0123, struct.pack("<f", 0.25))
    assert decode_tx_sdo(bytes([0, 5, 0, 0])) == (5, b"")  # a 0.6.11 write confirmation without value
    with pytest.raises(BadFrame):
        decode_tx_sdo(b"\x00\x01")


def test_requests_are_rtr_or_empty_data_frames_on_the_reply_id() -> None:
    rtr = request_frame(1, 0x00, remote=True)
    assert (rtr.arbitration_id, rtr.is_remote_frame, rtr.dlc) == (0x020, True, 0)
    empty = request_frame(1, 0x03, remote=False)
    assert (empty.arbitration_id, empty.is_remote_frame, bytes(empty.data)) == (0x023, False, b"")


def test_codec_for_names_the_firmwares() -> None:
    assert codec_for("0.5") is CODEC_05 and codec_for("0.6") is CODEC_06
    with pytest.raises(ValueError, match=r"0\.7"):
        codec_for("0.7")


def test_0_6_state_names_include_the_states_0_5_lacks() -> None:
    assert CODEC_06.state_name(14) == "ANTICOGGING_CALIBRATION"
    assert CODEC_05.state_name(14) == "STATE_14"
    assert CODEC_06.state_name(8) == CODEC_05.state_name(8) == "CLOSED_LOOP_CONTROL"
