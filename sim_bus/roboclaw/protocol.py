"""RoboClaw packet serial, written from the user manual's packet serial chapter (pure).

- Packets: [address 0x80..0x87, command, big-endian data, CRC16]; CRC16 poly 0x1021, init 0,
  over address + command + data. Write commands are answered 0xFF, invalid packets (bad CRC,
  unknown command) not at all.
- Read requests are [address, command] (no CRC); their replies are [data, CRC16 over the
  request's address and command plus the data].
- A gap of more than 10 ms between two bytes discards a partial packet.

The command table below lists the commands emulated, with their total request lengths.
"""

from __future__ import annotations

from typing import Final

ADDRESS_MIN: Final = 0x80
ADDRESS_MAX: Final = 0x87
ACK: Final = b"\xff"

CMD_SET_SERIAL_TIMEOUT: Final = 14  # u8, 100 ms units, 0 disables
CMD_READ_SERIAL_TIMEOUT: Final = 15
CMD_READ_ENCODER_M1: Final = 16  # u32 count + status byte
CMD_READ_ENCODER_M2: Final = 17
CMD_READ_SPEED_M1: Final = 18  # i32 counts/s + direction byte (1: backwards)
CMD_READ_SPEED_M2: Final = 19
CMD_READ_VERSION: Final = 21  # text ending "\n", a NUL, then the CRC (which covers the NUL)
CMD_READ_MAIN_BATTERY: Final = 24  # u16 [0.1 V]
CMD_READ_LOGIC_BATTERY: Final = 25  # u16 [0.1 V]
CMD_READ_RAW_SPEED_M1: Final = 30  # i32 counts/s over the last 1/300 s + direction byte
CMD_READ_RAW_SPEED_M2: Final = 31
CMD_READ_BUFFERS: Final = 47  # u8 M1, u8 M2: 0x80 = empty (nothing buffered, last command done)
CMD_RESET_ENCODERS: Final = 20
CMD_SPEED_M1: Final = 35  # i32 counts/s
CMD_SPEED_M2: Final = 36
CMD_SPEED_M1M2: Final = 37  # i32, i32
CMD_READ_ENCODERS: Final = 78  # u32, u32 (no status)
CMD_READ_SPEEDS: Final = 79  # i32, i32 counts/s
CMD_READ_STATUS: Final = 90  # u32
CMD_READ_AVERAGE_SPEEDS: Final = 108  # i32, i32 counts/s

# total request length [bytes] per command: writes carry data + 2 CRC bytes, reads are 2 bytes
WRITE_LENGTHS: Final[dict[int, int]] = {
    CMD_SET_SERIAL_TIMEOUT: 5,
    CMD_RESET_ENCODERS: 4,
    CMD_SPEED_M1: 8,
    CMD_SPEED_M2: 8,
    CMD_SPEED_M1M2: 12,
}
READ_COMMANDS: Final = frozenset({
    CMD_READ_SERIAL_TIMEOUT, CMD_READ_ENCODER_M1, CMD_READ_ENCODER_M2, CMD_READ_ENCODERS,
    CMD_READ_SPEEDS, CMD_READ_STATUS, CMD_READ_AVERAGE_SPEEDS, CMD_READ_SPEED_M1, CMD_READ_SPEED_M2,
    CMD_READ_VERSION, CMD_READ_MAIN_BATTERY, CMD_READ_LOGIC_BATTERY, CMD_READ_RAW_SPEED_M1,
    CMD_READ_RAW_SPEED_M2, CMD_READ_BUFFERS,
})
BUFFER_EMPTY: Final = 0x80  # 47's value for a channel with no buffered command
SPEED_COMMANDS: Final = frozenset({CMD_SPEED_M1, CMD_SPEED_M2, CMD_SPEED_M1M2})

# Status (90) bits the emulation raises: driver fault of each channel.
DRIVER_FAULT_BITS: Final[dict[str, int]] = {"M1": 0x40, "M2": 0x80}
# Encoder status byte (16/17): wrap bits (cleared by the read) and direction.
ENC_UNDERFLOW, ENC_DIRECTION, ENC_OVERFLOW = 0x01, 0x02, 0x04


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC16 as the manual's C routine computes it: poly 0x1021, init 0, bit by bit, MSB first."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def request_length(command: int) -> int | None:
    """Total length of a request with this command [bytes], or None if not emulated."""
    if command in WRITE_LENGTHS:
        return WRITE_LENGTHS[command]
    if command in READ_COMMANDS:
        return 2
    return None


def write_is_valid(packet: bytes) -> bool:
    """A write request of the right length whose trailing CRC16 matches."""
    length = WRITE_LENGTHS[packet[1]]
    return len(packet) == length and crc16(packet[:-2]) == int.from_bytes(packet[-2:], "big")


def read_reply(request: bytes, data: bytes) -> bytes:
    """The reply to a read request: data + CRC16 over the request and the data."""
    return data + crc16(data, crc16(request)).to_bytes(2, "big")


class PacketParser:
    """Cuts a byte stream into requests; a gap over `gap_s` between bytes discards a partial packet."""

    def __init__(self, gap_s: float = 0.010) -> None:
        self.gap_s = gap_s
        self._buf = bytearray()
        self._last_s: float | None = None
        self.discarded = 0  # partial or unparseable packets thrown away

    def reset(self) -> None:
        self._buf.clear()
        self._last_s = None

    def feed(self, data: bytes, now_s: float = 0.0) -> list[bytes]:
        """Add bytes received at now_s [s]; return the complete requests."""
        if self._buf and self._last_s is not None and now_s - self._last_s > self.gap_s:
            self.discarded += 1
            self._buf.clear()
        self._last_s = now_s
        self._buf += data
        out: list[bytes] = []
        while len(self._buf) >= 2:
            length = request_length(self._buf[1])
            if length is None or not ADDRESS_MIN <= self._buf[0] <= ADDRESS_MAX:
                # Garbage: a real controller drops it and waits for the 10 ms gap; so does this one.
                self.discarded += 1
                self._buf.clear()
                break
            if len(self._buf) < length:
                break
            out.append(bytes(self._buf[:length]))
            del self._buf[:length]
        return out
