"""A standard-id CAN data frame built cheaply: the drivers' per-frame constructor.

`can.Message(arbitration_id=..., data=..., is_extended_id=False)` parses keyword arguments and
checks and converts its data on every call; a driver sends two or more frames every control
cycle, so `data_frame` fills the same slots directly. The result is an ordinary `can.Message`,
equal field by field to what that call builds (timestamp 0, not remote, not an error frame, no
channel, dlc = len(data), is_rx True: python-can's defaults).
"""

from __future__ import annotations

import can

__all__ = ["data_frame"]

_new_message = can.Message.__new__


def data_frame(arbitration_id: int, data: bytes | bytearray) -> can.Message:
    """can.Message(arbitration_id=arbitration_id, data=data, dlc=len(data), is_extended_id=False)."""
    msg = _new_message(can.Message)
    msg.timestamp = 0.0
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
