"""The simulator's cheap frame constructor builds what can.Message builds (sim_bus.device_frame)."""

from __future__ import annotations

import can
import pytest

from sim_bus.device_frame import device_frame

SLOTS = tuple(s for s in can.Message.__slots__ if s != "__weakref__")


@pytest.mark.parametrize("data", [b"", b"\x01", bytes(range(8))])
def test_device_frame_equals_can_message_field_by_field(data: bytes) -> None:
    fast = device_frame(0x009, data, 1.25)
    slow = can.Message(timestamp=1.25, arbitration_id=0x009, data=data, is_extended_id=False)
    assert {n: getattr(fast, n) for n in SLOTS} == {n: getattr(slow, n) for n in SLOTS}
    assert isinstance(fast.data, bytearray) and fast.data is not data  # its own bytes
