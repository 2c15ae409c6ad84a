"""Golden packets of every RoboClaw command the driver uses, checked against independent vectors.

The CRC reference here is Python's own `binascii.crc_hqx` (CRC-CCITT, poly 0x1021, no
reflection; with initial value 0 it is the CRC-16/XMODEM the RoboClaw manual describes), plus
the catalogue check value of CRC-16/XMODEM: crc("123456789") = 0x31C3. Packets are written out
byte by byte from the manual's layouts ([address, command, big-endian data, CRC high, CRC low]).
"""

from __future__ import annotations

import binascii
import math
import struct

import pytest

from drivers.roboclaw.protocol import (
    ENC_STATUS_OVERFLOW,
    ENC_STATUS_UNDERFLOW,
    CrcMismatch,
    EncoderUnwrapper,
    Nack,
    NoReply,
    ShortReply,
    channel_error_mask,
    check_ack,
    crc16,
    decode_encoder,
    decode_encoder_pair,
    decode_speed_pair,
    decode_status,
    describe_status,
    encode_drive_speeds,
    encode_set_serial_timeout,
    read_request,
    serial_timeout_value,
    wire_time_s,
)


def ref_crc(data: bytes) -> bytes:
    """Independent reference: the stdlib's CRC-CCITT with init 0, as two big-endian bytes."""
    return binascii.crc_hqx(data, 0).to_bytes(2, "big")


def reply(address: int, command: int, data: bytes) -> bytes:
    """A reply as the manual describes it: data, then the CRC over sent address + command + data."""
    return data + ref_crc(bytes((address, command)) + data)


def test_crc16_matches_the_xmodem_catalogue_check_value() -> None:
    assert crc16(b"123456789") == 0x31C3  # CRC-16/XMODEM check value (reveng catalogue)


def test_crc16_matches_the_stdlib_reference_on_every_byte_value() -> None:
    data = bytes(range(256))
    assert crc16(data).to_bytes(2, "big") == ref_crc(data)
    # continuing from a running CRC equals one pass over the concatenation
    assert crc16(data[100:], crc16(data[:100])) == crc16(data)


def test_drive_both_motors_with_signed_speed_is_command_37_with_two_big_endian_i32() -> None:
    # 1000 = 0x000003E8, -1000 = 0xFFFFFC18 (two's complement)
    body = bytes([0x80, 37, 0x00, 0x00, 0x03, 0xE8, 0xFF, 0xFF, 0xFC, 0x18])
    assert encode_drive_speeds(0x80, 1000, -1000) == body + ref_crc(body)


def test_drive_speeds_clamp_to_the_i32_range() -> None:
    body = bytes([0x81, 37]) + struct.pack(">ii", 2**31 - 1, -(2**31))
    assert encode_drive_speeds(0x81, 10**12, -(10**12)) == body + ref_crc(body)


def test_set_serial_timeout_is_command_14_in_100_ms_units() -> None:
    # 0.5 s / 0.1 s = 5
    body = bytes([0x80, 14, 5])
    assert encode_set_serial_timeout(0x80, 0.5) == body + ref_crc(body)
    assert serial_timeout_value(25.5) == 255
    assert serial_timeout_value(0.0) == 0  # disables the controller's timeout
    with pytest.raises(ValueError):
        serial_timeout_value(25.6)


@pytest.mark.parametrize("command", [16, 17, 79, 90])
def test_read_requests_are_address_and_command_without_crc(command: int) -> None:
    assert read_request(0x82, command) == bytes([0x82, command])


def test_addresses_outside_0x80_to_0x87_are_refused() -> None:
    with pytest.raises(ValueError):
        read_request(0x88, 16)
    with pytest.raises(ValueError):
        encode_drive_speeds(0x7F, 0, 0)


def test_encoder_reply_16_is_u32_count_and_status_with_crc_over_the_request() -> None:
    data = bytes([0x12, 0x34, 0x56, 0x78, ENC_STATUS_OVERFLOW])
    assert decode_encoder(0x80, 16, reply(0x80, 16, data)) == (0x12345678, ENC_STATUS_OVERFLOW)


def test_a_reply_to_m1_does_not_pass_as_a_reply_to_m2() -> None:
    data = bytes([0, 0, 0, 7, 0])
    with pytest.raises(CrcMismatch):
        decode_encoder(0x80, 17, reply(0x80, 16, data))


def test_ispeeds_reply_79_is_two_signed_i32() -> None:
    data = struct.pack(">ii", -300, 600)
    assert decode_speed_pair(0x80, 79, reply(0x80, 79, data)) == (-300, 600)


def test_encoders_reply_78_is_two_u32_without_status() -> None:
    data = bytes([0xFF, 0xFF, 0xFF, 0xFF, 0, 0, 0, 1])
    assert decode_encoder_pair(0x80, reply(0x80, 78, data)) == (0xFFFFFFFF, 1)


def test_status_reply_90_is_u32_and_errors_map_to_their_channel() -> None:
    data = bytes([0x00, 0x01, 0x00, 0x40])  # M1 over-current warning 0x10000 + M1 driver fault 0x40
    bits = decode_status(0x80, reply(0x80, 90, data))
    assert bits == 0x00010040
    assert describe_status(bits) == "M1_DRIVER_FAULT|M1_OVER_CURRENT_WARNING"
    assert bits & channel_error_mask("M1") == 0x40  # the warning is not an error
    assert bits & channel_error_mask("M2") == 0  # M1's fault does not stop M2
    assert 0x01 & channel_error_mask("M2") == 0x01  # E-stop stops both


@pytest.mark.parametrize(
    ("raw", "error"),
    [(b"", NoReply), (b"\x00\x00\x00", ShortReply), (b"\x00\x00\x00\x00\x00\x00\x00", CrcMismatch)],
    ids=["missing", "short", "bad-crc"],
)
def test_unusable_replies_raise_instead_of_returning_values(raw: bytes, error: type[Exception]) -> None:
    with pytest.raises(error):
        decode_encoder(0x80, 16, raw)


def test_writes_are_acknowledged_with_0xff_only() -> None:
    check_ack(b"\xff")
    with pytest.raises(NoReply):
        check_ack(b"")
    with pytest.raises(Nack):
        check_ack(b"\x00")


def test_wire_time_of_one_cycle_at_115200_baud_is_3_7_ms() -> None:
    # 37: 12 + 1, 16: 2 + 7, 17: 2 + 7, 79: 2 + 10 = 43 bytes * 10 bits / 115200 = 3.733 ms
    assert wire_time_s(43, 115200) == pytest.approx(43 * 10 / 115200)
    assert math.isclose(wire_time_s(43, 115200), 0.003733, rel_tol=1e-3)


# ------------------------------------------------------------------------ 32-bit unwrapping
def test_unwrapping_continues_forward_through_the_32_bit_wrap() -> None:
    u = EncoderUnwrapper()
    assert u.update(0xFFFFFFF0) == 0xFFFFFFF0
    # 0xFFFFFFF0 + 0x20 = 2**32 + 0x10: the register shows 0x10 with the overflow bit
    assert u.update(0x10, ENC_STATUS_OVERFLOW) == 2**32 + 0x10
    assert (u.wraps, u.mismatches) == (1, 0)


def test_unwrapping_continues_backward_through_zero() -> None:
    u = EncoderUnwrapper()
    u.update(5)
    assert u.update(0xFFFFFFFB, ENC_STATUS_UNDERFLOW) == -5  # 5 - 10
    assert u.wraps == 1


def test_a_wrap_whose_status_bit_was_lost_is_still_unwrapped() -> None:
    u = EncoderUnwrapper()
    u.update(0xFFFFFF00)
    assert u.update(0x100, 0) == 2**32 + 0x100
    assert u.mismatches == 0


def test_a_wrap_bit_without_a_wrap_is_counted_and_cannot_make_the_count_jump() -> None:
    u = EncoderUnwrapper()
    u.update(0x10)
    # Believing the bit would put the count at 0x20 + 2**32 (a 2**32-count step in one read):
    # the 16-count step stands and the disagreement is counted.
    assert u.update(0x20, ENC_STATUS_OVERFLOW) == 0x20
    assert (u.wraps, u.mismatches) == (0, 1)


def test_both_wrap_bits_after_oscillating_across_the_wrap_are_consistent() -> None:
    u = EncoderUnwrapper()
    u.update(2)
    assert u.update(3, ENC_STATUS_OVERFLOW | ENC_STATUS_UNDERFLOW) == 3
    assert u.mismatches == 0
