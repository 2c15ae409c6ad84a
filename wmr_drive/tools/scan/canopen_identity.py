"""A CANopen node's identity from its SDO upload answers (pure): 0x1000, 0x1018:1-4, 0x1008.

0x1000 device type: u32, low 16 bits the device profile (402: CiA 402 drive), high 16 bits the
profile's additional information. 0x1018 identity: sub 1 vendor id, 2 product code, 3 revision
number, 4 serial number, each u32. 0x1008 manufacturer device name: a visible string (segmented
upload when longer than 4 bytes; some devices pad it with NULs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

CIA402_PROFILE: Final = 402
IDENTITY_SUBS: Final = {1: "vendor_id", 2: "product_code", 3: "revision", 4: "serial"}


@dataclass(frozen=True, slots=True)
class CanopenIdentity:
    """What one CANopen node answered (None: not answered / aborted)."""

    node_id: int
    device_type: int | None = None
    vendor_id: int | None = None
    product_code: int | None = None
    revision: int | None = None
    serial: int | None = None
    device_name: str | None = None
    nmt_state: str | None = None

    @property
    def profile(self) -> int | None:
        return None if self.device_type is None else self.device_type & 0xFFFF

    @property
    def is_cia402(self) -> bool:
        return self.profile == CIA402_PROFILE


def decode_u32(data: bytes | None) -> int | None:
    """An unsigned 32-bit answer (little-endian; shorter answers are zero-extended), None if absent."""
    if data is None or not data or len(data) > 4:
        return None
    return int.from_bytes(data, "little")


def decode_visible_string(data: bytes | None) -> str | None:
    """A VISIBLE_STRING answer without trailing NULs and spaces; None if absent or empty."""
    if data is None:
        return None
    text = data.split(b"\x00", 1)[0].decode("latin-1").strip()
    return text or None


def identity_from_uploads(node_id: int, uploads: dict[tuple[int, int], bytes | None],
                          nmt_state: str | None = None) -> CanopenIdentity:
    """The identity from raw upload answers keyed by (index, subindex)."""
    ids = {name: decode_u32(uploads.get((0x1018, sub))) for sub, name in IDENTITY_SUBS.items()}
    return CanopenIdentity(
        node_id=node_id,
        device_type=decode_u32(uploads.get((0x1000, 0))),
        device_name=decode_visible_string(uploads.get((0x1008, 0))),
        nmt_state=nmt_state,
        **ids,
    )
