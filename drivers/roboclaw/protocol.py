"""Basicmicro RoboClaw packet serial: CRC16, packets, reply checks, encoder wrap checks. Pure (no I/O).

Facts checked against the Basicmicro "RoboClaw Series User Manual" (Packet Serial and command
pages) and Basicmicro's own Arduino/C library (`read_n`, `write_n`, command enum):

- A packet is [address 0x80..0x87, command, data..., CRC16 high byte, CRC16 low byte]; every
  multi-byte value is big-endian. CRC16: polynomial 0x1021, initial value 0, no reflection, no
  final xor (CRC-16/XMODEM), over address + command + data.
- Write commands are answered with one byte 0xFF when the packet was valid; an invalid packet
  (bad CRC, wrong length) gets no answer at all. Read commands are sent as [address, command]
  only (no CRC); the reply is [data..., CRC16] where the CRC covers the *sent* address and
  command followed by the received data: a reply to another command fails the check.
- More than ~10 ms between two bytes of a packet makes the controller discard the packet; after
  a failed exchange the host waits for its reply timeout, which also resynchronises it.
- 14 Set Serial Timeout: one byte in 100 ms units (0..255 = 0..25.5 s, 0 disables). When no
  packet arrives within it, both motors stop by themselves. 15 reads it back (value + CRC).
- 16 / 17 Read Encoder M1 / M2: u32 count (0..4294967295, wraps) + status byte: bit0 underflow,
  bit1 direction (1 backwards), bit2 overflow; the wrap bits are cleared by the read.
- 18 / 19 Read Encoder Speed M1 / M2: u32 counts/s + direction byte (not used here).
- 21 Read Firmware Version: up to 48 bytes of text ending in a line feed and a NUL, e.g.
  "USB Roboclaw 2x15a v4.2.8\n\0", then CRC16 over address + command + text + NUL (the NUL
  included, as Basicmicro's libraries compute it). Its length varies by model: a reply is
  complete two bytes after the NUL. The driver reads it after every (re)open (identity).
- 20 Reset Quadrature Encoders (both to zero; not used: the driver keeps its own origin).
- 35 / 36 / 37 Drive M1 / M2 / both With Signed Speed: i32 counts/s ("QPPS") each; the
  controller's own velocity PID holds it. The driver uses 37 (one packet for both motors).
- 78 Read Encoder Counters: two u32 (M1, M2) + CRC, and *no* status byte. Because the wrap
  bits exist only in 16/17's status byte, the driver reads 16 and 17 (6 more bytes per cycle).
- 79 Read ISpeeds: two i32, counts/s measured over the last 1/300 s (M1, M2) + CRC.
- 108 Read Motor Average Speeds: two i32, counts/s averaged over the last *second*: far too
  slow for a 100 Hz loop, so the driver uses 79.
- 90 Read Status: the current firmware answers a u32 bit field + CRC (older firmware answered
  16 bits with a different bit table; not supported here). Bits below 0x10000 are errors.

Units on the wire: encoder counts (quadrature counts of the motor encoder) and counts/s.
"""

from __future__ import annotations

import struct
from typing import Final

from drivers.common import CounterUnwrapper

__all__ = [
    "ACK",
    "CMD_DRIVE_M1M2_SPEED",
    "CMD_DRIVE_M1_SPEED",
    "CMD_DRIVE_M2_SPEED",
    "CMD_READ_AVERAGE_SPEEDS",
    "CMD_READ_ENCODERS",
    "CMD_READ_ENCODER_M1",
    "CMD_READ_ENCODER_M2",
    "CMD_READ_ISPEEDS",
    "CMD_READ_SERIAL_TIMEOUT",
    "CMD_READ_STATUS",
    "CMD_READ_VERSION",
    "CMD_SET_SERIAL_TIMEOUT",
    "ENC_STATUS_DIRECTION",
    "ENC_STATUS_OVERFLOW",
    "ENC_STATUS_UNDERFLOW",
    "ERROR_MASK",
    "READ_REPLY_LENGTHS",
    "STATUS_BIT_NAMES",
    "VERSION_MAX_LEN",
    "BadReply",
    "CrcMismatch",
    "EncoderUnwrapper",
    "Nack",
    "NoReply",
    "ShortReply",
    "channel_error_mask",
    "check_ack",
    "check_reply",
    "crc16",
    "decode_encoder",
    "decode_encoder_pair",
    "decode_speed_pair",
    "decode_status",
    "decode_version",
    "describe_status",
    "encode_drive_speeds",
    "encode_set_serial_timeout",
    "read_request",
    "serial_timeout_value",
    "version_reply_complete",
    "wire_time_s",
    "write_packet",
]

CMD_SET_SERIAL_TIMEOUT: Final = 14  # write: u8 [x 100 ms]
CMD_READ_SERIAL_TIMEOUT: Final = 15  # read: u8
CMD_READ_ENCODER_M1: Final = 16  # read: u32 count, u8 status
CMD_READ_ENCODER_M2: Final = 17  # read: u32 count, u8 status
CMD_READ_VERSION: Final = 21  # read: text + "\n" + NUL (<= 48 bytes), CRC16
CMD_DRIVE_M1_SPEED: Final = 35  # write: i32 counts/s
CMD_DRIVE_M2_SPEED: Final = 36  # write: i32 counts/s
CMD_DRIVE_M1M2_SPEED: Final = 37  # write: i32 M1 counts/s, i32 M2 counts/s
CMD_READ_ENCODERS: Final = 78  # read: u32 M1, u32 M2 (no status byte)
CMD_READ_ISPEEDS: Final = 79  # read: i32 M1, i32 M2 counts/s over 1/300 s
CMD_READ_STATUS: Final = 90  # read: u32 status bits
CMD_READ_AVERAGE_SPEEDS: Final = 108  # read: i32 M1, i32 M2 counts/s over 1 s

ACK: Final = 0xFF
VERSION_MAX_LEN: Final = 48  # Read Version's text, line feed and NUL [bytes], before the CRC

# Reply length in bytes (data + 2 CRC bytes) of each read command used or emulated.
READ_REPLY_LENGTHS: Final[dict[int, int]] = {
    CMD_READ_SERIAL_TIMEOUT: 1 + 2,
    CMD_READ_ENCODER_M1: 5 + 2,
    CMD_READ_ENCODER_M2: 5 + 2,
    CMD_READ_ENCODERS: 8 + 2,
    CMD_READ_ISPEEDS: 8 + 2,
    CMD_READ_STATUS: 4 + 2,
    CMD_READ_AVERAGE_SPEEDS: 8 + 2,
}

ENC_STATUS_UNDERFLOW: Final = 0x01  # counter wrapped 0 -> 0xFFFFFFFF since the last read
ENC_STATUS_DIRECTION: Final = 0x02  # 1: turning backwards
ENC_STATUS_OVERFLOW: Final = 0x04  # counter wrapped 0xFFFFFFFF -> 0 since the last read

STATUS_BIT_NAMES: Final[dict[int, str]] = {
    0x00000001: "E_STOP",
    0x00000002: "TEMPERATURE_ERROR",
    0x00000004: "TEMPERATURE2_ERROR",
    0x00000008: "MAIN_VOLTAGE_HIGH_ERROR",
    0x00000010: "LOGIC_VOLTAGE_HIGH_ERROR",
    0x00000020: "LOGIC_VOLTAGE_LOW_ERROR",
    0x00000040: "M1_DRIVER_FAULT",
    0x00000080: "M2_DRIVER_FAULT",
    0x00000100: "M1_SPEED_ERROR",
    0x00000200: "M2_SPEED_ERROR",
    0x00000400: "M1_POSITION_ERROR",
    0x00000800: "M2_POSITION_ERROR",
    0x00001000: "M1_CURRENT_ERROR",
    0x00002000: "M2_CURRENT_ERROR",
    0x00010000: "M1_OVER_CURRENT_WARNING",
    0x00020000: "M2_OVER_CURRENT_WARNING",
    0x00040000: "MAIN_VOLTAGE_HIGH_WARNING",
    0x00080000: "MAIN_VOLTAGE_LOW_WARNING",
    0x00100000: "TEMPERATURE_WARNING",
    0x00200000: "TEMPERATURE2_WARNING",
    0x00400000: "S4_SIGNAL_TRIGGERED",
    0x00800000: "S5_SIGNAL_TRIGGERED",
    0x01000000: "SPEED_ERROR_LIMIT_WARNING",
    0x02000000: "POSITION_ERROR_LIMIT_WARNING",
}
"""Status bit -> name (command 90, current firmware)."""

ERROR_MASK: Final = 0x0000FFFF  # the error bits; above are warnings and input states
_COMMON_ERRORS: Final = 0x0000003F  # e-stop, temperatures, voltages: stop both motors
_M1_ERRORS: Final = 0x00000040 | 0x00000100 | 0x00000400 | 0x00001000
_M2_ERRORS: Final = 0x00000080 | 0x00000200 | 0x00000800 | 0x00002000

_U32_U8 = struct.Struct(">IB")
_U32_U32 = struct.Struct(">II")
_I32_I32 = struct.Struct(">ii")
_U32 = struct.Struct(">I")
_I32_MIN, _I32_MAX = -(1 << 31), (1 << 31) - 1


class BadReply(ValueError):
    """A reply that must not be used as a value (counted, retried, never returned)."""


class NoReply(BadReply):
    """Nothing arrived within the reply timeout."""


class ShortReply(BadReply):
    """Fewer bytes than the command's reply length arrived within the timeout."""


class CrcMismatch(BadReply):
    """The reply's CRC16 does not match address + command + data."""


class Nack(BadReply):
    """A write was answered with something other than 0xFF."""


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE: Final = _crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC16 of `data` (poly 0x1021, init 0, MSB first), optionally continuing from `crc`."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[((crc >> 8) ^ byte) & 0xFF]
    return crc


def _check_address(address: int) -> None:
    if not 0x80 <= address <= 0x87:
        raise ValueError(f"RoboClaw address must be 0x80..0x87, got 0x{address:X}")


def write_packet(address: int, command: int, data: bytes = b"") -> bytes:
    """[address, command, data..., CRC16 big-endian]."""
    _check_address(address)
    head = bytes((address, command)) + data
    return head + crc16(head).to_bytes(2, "big")


def read_request(address: int, command: int) -> bytes:
    """A read command: [address, command] (reads carry no CRC; the reply does)."""
    _check_address(address)
    return bytes((address, command))


def serial_timeout_value(timeout_s: float) -> int:
    """Command 14's byte for `timeout_s` [s]: round(timeout_s / 0.1), which must fit 0..255."""
    value = round(timeout_s * 10.0)
    if not 0 <= value <= 255:
        raise ValueError(f"serial timeout must be 0..25.5 s, got {timeout_s!r}")
    return value


def encode_set_serial_timeout(address: int, timeout_s: float) -> bytes:
    """14 Set Serial Timeout [s, sent in 100 ms units]; 0 disables the controller's timeout."""
    return write_packet(address, CMD_SET_SERIAL_TIMEOUT, bytes((serial_timeout_value(timeout_s),)))


def encode_drive_speeds(address: int, m1_counts_s: int, m2_counts_s: int) -> bytes:
    """37 Drive M1/M2 With Signed Speed: two i32 [counts/s], clamped to the i32 range."""
    m1 = min(max(int(m1_counts_s), _I32_MIN), _I32_MAX)
    m2 = min(max(int(m2_counts_s), _I32_MIN), _I32_MAX)
    return write_packet(address, CMD_DRIVE_M1M2_SPEED, _I32_I32.pack(m1, m2))


def check_ack(reply: bytes | bytearray) -> None:
    """Raise NoReply / Nack unless `reply` is the single byte 0xFF."""
    if not reply:
        raise NoReply("no acknowledgement")
    if reply[0] != ACK:
        raise Nack(f"acknowledgement 0x{reply[0]:02X}, expected 0xFF")


def check_reply(address: int, command: int, reply: bytes | bytearray) -> bytes:
    """The data bytes of a read reply, after checking its length and CRC.

    Raises NoReply (empty), ShortReply (too few bytes) or CrcMismatch.
    """
    expected = READ_REPLY_LENGTHS[command]
    if not reply:
        raise NoReply(f"command {command}: no reply")
    if len(reply) < expected:
        raise ShortReply(f"command {command}: {len(reply)} of {expected} bytes")
    data = bytes(reply[: expected - 2])
    got = int.from_bytes(reply[expected - 2 : expected], "big")
    want = crc16(data, crc16(bytes((address, command))))
    if got != want:
        raise CrcMismatch(f"command {command}: CRC 0x{got:04X}, expected 0x{want:04X}")
    return data


def decode_encoder(address: int, command: int, reply: bytes | bytearray) -> tuple[int, int]:
    """(count u32, status byte) of a 16/17 reply; BadReply if it cannot be used."""
    count, status = _U32_U8.unpack(check_reply(address, command, reply))
    return count, status


def decode_encoder_pair(address: int, reply: bytes | bytearray) -> tuple[int, int]:
    """(M1 count, M2 count) u32 of a 78 reply."""
    m1, m2 = _U32_U32.unpack(check_reply(address, CMD_READ_ENCODERS, reply))
    return m1, m2


def decode_speed_pair(address: int, command: int, reply: bytes | bytearray) -> tuple[int, int]:
    """(M1, M2) signed speeds [counts/s] of a 79 or 108 reply."""
    m1, m2 = _I32_I32.unpack(check_reply(address, command, reply))
    return m1, m2


def version_reply_complete(reply: bytes | bytearray) -> bool:
    """True once a Read Version reply has its NUL and the two CRC bytes after it (or is at its longest)."""
    nul = reply.find(0)
    return (nul >= 0 and len(reply) >= nul + 3) or len(reply) >= VERSION_MAX_LEN + 2


def decode_version(address: int, reply: bytes | bytearray) -> str:
    """The text of a 21 reply without its line feed and NUL; BadReply if it cannot be used.

    Raises NoReply (empty), ShortReply (no NUL within 48 bytes, or the CRC cut off),
    CrcMismatch, or BadReply (text that is not printable ASCII: not a RoboClaw talking).
    """
    if not reply:
        raise NoReply(f"command {CMD_READ_VERSION}: no reply")
    nul = bytes(reply[:VERSION_MAX_LEN]).find(0)
    if nul < 0 or len(reply) < nul + 3:
        raise ShortReply(f"command {CMD_READ_VERSION}: {len(reply)} bytes, no complete version")
    data = bytes(reply[: nul + 1])
    got = int.from_bytes(reply[nul + 1 : nul + 3], "big")
    want = crc16(data, crc16(bytes((address, CMD_READ_VERSION))))
    if got != want:
        raise CrcMismatch(f"command {CMD_READ_VERSION}: CRC 0x{got:04X}, expected 0x{want:04X}")
    text = data[:-1].rstrip(b"\r\n")
    if not all(0x20 <= b < 0x7F for b in text):
        raise BadReply(f"command {CMD_READ_VERSION}: not a version string: {text!r}")
    return text.decode("ascii")


def decode_status(address: int, reply: bytes | bytearray) -> int:
    """The u32 status bits of a 90 reply."""
    (bits,) = _U32.unpack(check_reply(address, CMD_READ_STATUS, reply))
    return int(bits)


def channel_error_mask(channel: str) -> int:
    """The error bits that stop motor `channel` ("M1" or "M2"): common errors plus its own."""
    if channel == "M1":
        return _COMMON_ERRORS | _M1_ERRORS
    if channel == "M2":
        return _COMMON_ERRORS | _M2_ERRORS
    raise ValueError(f"channel must be 'M1' or 'M2', got {channel!r}")


def describe_status(bits: int) -> str:
    """Names of the set status bits joined by "|" ("" when none); unknown bits in hex."""
    names = [name for bit, name in STATUS_BIT_NAMES.items() if bits & bit]
    unknown = bits & ~sum(STATUS_BIT_NAMES)
    if unknown:
        names.append(f"UNKNOWN_BITS_0x{unknown:08X}")
    return "|".join(names)


def wire_time_s(n_bytes: int, baudrate: int) -> float:
    """Time [s] `n_bytes` take on the line at `baudrate` (8N1: 10 bits per byte)."""
    return n_bytes * 10.0 / baudrate


class EncoderUnwrapper(CounterUnwrapper):
    """Turns the controller's 32-bit wrapping counter into a continuous count [counts].

    The shared `drivers.common.CounterUnwrapper` (u32) unwraps; the status byte's wrap bits are
    honoured as a check of each step: an overflow bit must come with a forward wrap, an
    underflow bit with a backward one. Where they disagree, believing the bit would mean a step
    of at least 2**31 counts in one read interval, which cannot happen: the difference is kept
    and the disagreement counted in `mismatches` (a stale or spurious bit). A wrap seen without
    its bit (the reply carrying it was lost, and that read cleared it) is counted in `wraps` as
    usual.
    """

    __slots__ = ("mismatches",)

    def __init__(self) -> None:
        super().__init__(32)
        self.mismatches = 0  # wrap bits that contradicted the step

    def update(self, raw: int, status: int = 0) -> int:
        """Take one u32 reading and its status byte; return the continuous count."""
        first = not self.started
        total = super().update(raw)
        if first:
            return total  # the first reading is taken as is (its bits may predate us; the drive keeps an origin)
        wrap = self.last_wrap
        seen = ENC_STATUS_OVERFLOW if wrap > 0 else ENC_STATUS_UNDERFLOW if wrap < 0 else 0
        bits = status & (ENC_STATUS_OVERFLOW | ENC_STATUS_UNDERFLOW)
        if bits and bits != seen and bits != ENC_STATUS_OVERFLOW | ENC_STATUS_UNDERFLOW:
            self.mismatches += 1  # both bits: wrapped there and back since the last read, fine
        return total
