"""OMG CDR (XCDR1, "plain CDR") as ROS 2 puts it on the wire: just what our messages need.

A ROS 2 payload is a 4-byte encapsulation header, ``00 01 00 00`` for little endian
(``00 00 00 00`` big endian), then the fields in order, each primitive aligned to its own size
counted from the end of the header; a string is a uint32 length that counts a terminating NUL,
the bytes and the NUL; a sequence is a uint32 count and its items; a fixed array is its items.

The writer produces little endian only (what every ROS 2 middleware on x86/ARM sends). The
reader takes either byte order and is strict, because cmd_vel payloads come from the network:
every read is bounds-checked, strings must be NUL-terminated UTF-8 of bounded length, and
`finish()` refuses trailing bytes beyond the up-to-3 bytes of padding some writers append.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

CDR_LE = b"\x00\x01"
CDR_BE = b"\x00\x00"
HEADER_LE = CDR_LE + b"\x00\x00"
MAX_STRING_BYTES = 256  # frame ids and joint names: longer ones are refused, not truncated
MAX_TRAILING_PAD = 3


class CdrError(ValueError):
    """A payload is not the CDR of the expected message; the message says where and why."""


class CdrWriter:
    """Little endian XCDR1 with the encapsulation header; `bytes()` returns the payload."""

    def __init__(self) -> None:
        self._body = bytearray()

    def _align(self, size: int) -> None:
        self._body += b"\0" * (-len(self._body) % size)

    def int32(self, value: int) -> None:
        self._align(4)
        self._body += struct.pack("<i", value)

    def uint32(self, value: int) -> None:
        self._align(4)
        self._body += struct.pack("<I", value)

    def float64(self, value: float) -> None:
        self._align(8)
        self._body += struct.pack("<d", value)

    def float64s(self, values: Sequence[float]) -> None:
        """A fixed-size array of float64 (no count), e.g. a 6x6 covariance."""
        self._align(8)
        self._body += struct.pack(f"<{len(values)}d", *values)

    def float64_sequence(self, values: Sequence[float]) -> None:
        self.uint32(len(values))
        if values:
            self.float64s(values)

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\0"
        self.uint32(len(data))
        self._body += data

    def string_sequence(self, texts: Sequence[str]) -> None:
        self.uint32(len(texts))
        for text in texts:
            self.string(text)

    def bytes(self) -> bytes:
        return HEADER_LE + bytes(self._body)


class CdrReader:
    """Reads one payload front to back; every method raises CdrError on malformed input."""

    def __init__(self, payload: bytes) -> None:
        if len(payload) < 4:
            raise CdrError(f"payload is {len(payload)} bytes: shorter than the CDR header")
        kind = payload[:2]
        if kind == CDR_LE:
            self._order = "<"
        elif kind == CDR_BE:
            self._order = ">"
        else:  # XCDR2, parameter lists, ...: not what a ROS 2 Twist publisher sends
            raise CdrError(f"unsupported CDR encapsulation {kind.hex()} (expected 0001 or 0000)")
        self._data = memoryview(payload)[4:]
        self._pos = 0

    def _take(self, fmt: str, size: int) -> tuple[float | int, ...]:
        self._pos += -self._pos % size  # aligned to its own size
        return self._unpack(fmt, self._pos + size)

    def _unpack(self, fmt: str, end: int) -> tuple[float | int, ...]:
        if end > len(self._data):
            raise CdrError(f"payload ends at byte {len(self._data) + 4}, field needs {end + 4}")
        values = struct.unpack_from(self._order + fmt, self._data, self._pos)
        self._pos = end
        return values

    def int32(self) -> int:
        return int(self._take("i", 4)[0])

    def uint32(self) -> int:
        return int(self._take("I", 4)[0])

    def float64(self) -> float:
        return float(self._take("d", 8)[0])

    def finite_float64s(self, count: int, what: str) -> tuple[float, ...]:
        """`count` float64 values, all finite (NaN and infinity are refused)."""
        self._pos += -self._pos % 8
        values = tuple(float(v) for v in self._unpack(f"{count}d", self._pos + 8 * count))
        if not all(math.isfinite(v) for v in values):
            raise CdrError(f"{what}: non-finite number")
        return values

    def string(self, what: str) -> str:
        length = self.uint32()
        if length == 0 or length > MAX_STRING_BYTES + 1:
            raise CdrError(f"{what}: string length {length} outside 1..{MAX_STRING_BYTES + 1}")
        end = self._pos + length
        if end > len(self._data):
            raise CdrError(f"{what}: string runs past the end of the payload")
        raw = bytes(self._data[self._pos : end])
        self._pos = end
        if raw[-1] != 0 or 0 in raw[:-1]:
            raise CdrError(f"{what}: string not terminated by its only NUL")
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            raise CdrError(f"{what}: string is not UTF-8") from None

    def finish(self) -> None:
        """Refuse anything after the last field beyond a writer's alignment padding."""
        extra = len(self._data) - self._pos
        if extra > MAX_TRAILING_PAD:
            raise CdrError(f"{extra} bytes after the last field")
