"""The drivers' cheap frame constructor builds what can.Message builds (drivers.can_frame)."""

from __future__ import annotations

import can
import pytest

from drivers.can_frame import data_frame
from drivers.odrive.frames import arbitration_id, encode_set_input_vel, encode_set_input_vel_on

SLOTS = tuple(s for s in can.Message.__slots__ if s != "__weakref__")


def _fields(msg: can.Message) -> dict[str, object]:
    return {name: getattr(msg, name) for name in SLOTS}


@pytest.mark.parametrize("data", [b"", b"\x01", bytes(range(8)), bytearray(b"\xff\x00")])
def test_data_frame_equals_can_message_field_by_field(data: bytes) -> None:
    fast = data_frame(0x12D, data)
    slow = can.Message(arbitration_id=0x12D, data=data, dlc=len(data), is_extended_id=False)
    assert _fields(fast) == _fields(slow)
    assert isinstance(fast.data, bytearray) and fast.data is not data  # its own bytes
    assert fast.equals(slow, timestamp_delta=None)


def test_set_input_vel_on_a_precomputed_id_is_the_same_frame_and_refuses_the_same_values() -> None:
    can_id = arbitration_id(3, 0x0D)
    for vel in (0.0, -12.5, 1e-3, 3.4e38):
        assert _fields(encode_set_input_vel_on(can_id, vel)) == _fields(encode_set_input_vel(3, vel))
    for bad in (float("nan"), float("inf"), -float("inf"), 3.5e38):
        with pytest.raises(ValueError, match="vel_rev_s"):
            encode_set_input_vel_on(can_id, bad)
