"""The emulated devices' frames, built cheaply: one `can.Message` per frame a device sends.

`can.Message(timestamp=..., arbitration_id=..., data=..., is_extended_id=False)` parses keyword
arguments and checks and converts its data on every call; the simulated robot sends two or more
frames every control period, so `device_frame` fills the same slots directly. The result is an
ordinary `can.Message`, equal field by field to what that call builds.
"""

from __future__ import annotations

import can

__all__ = ["device_frame"]

_new_message = can.Message.__new__


def device_frame(arbitration_id: int, data: bytes, timestamp_s: float) -> can.Message:
    """can.Message(timestamp=timestamp_s, arbitration_id=arbitration_id, data=data, is_extended_id=False)."""
    msg = _new_message(can.Message)
    msg.timestamp = timestamp_s
    msg.arbitration_id = arbitration_id
    msg.is_extended_id = False
    msg.is_remote_frame = False
    msg.is_error_frame = False
    msg.channel = None
    msg.data = bytearray(data)
    msg.dlc = len(data)
    msg.is_fd = False
    msg.is_rx = True
    msg.bitrate_switch = False
    msg.error_state_indicator = False
    return msg
