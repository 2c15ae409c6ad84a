"""CANSimple message tables: one `MessageSpec` per command id, laid out as ODrive's DBC lays it out.

Each firmware's codec (`codec05`, `codec06`) lists its messages as tables of little-endian
signals (start bit, width, kind, scale), i.e. the DBC's own description, so that every message
of each firmware can be encoded, decoded and checked against that firmware's DBC with one piece
of code. The driver's hot path (Set_Input_Vel, Get_Encoder_Estimates, Heartbeat) uses
precompiled `struct` layouts in `frames` and the codecs instead; the tests check both against
the DBC.

Pure: no bus, no clock.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final, Literal

import can

from drivers.can_frame import data_frame
from drivers.can_port import BadFrame

__all__ = [
    "MessageSpec",
    "Signal",
    "decode_message",
    "encode_message",
    "message_table",
    "request_frame",
]

SignalKind = Literal["uint", "int", "float", "bool"]
Sender = Literal["host", "drive", "both"]

_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_FLOAT32_MAX: Final = 3.4028234663852886e38
MAX_NODE_ID: Final = 0x3F


@dataclass(frozen=True, slots=True)
class Signal:
    """One DBC signal: bits [start_bit, start_bit + bits) of the little-endian payload.

    kind "float" is an IEEE-754 float32 (bits = 32); "int" is two's complement; physical value
    = raw * scale (only Set_Input_Pos's Vel_FF and Torque_FF have a scale, 0.001).
    """

    name: str
    start_bit: int
    bits: int
    kind: SignalKind = "uint"
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.kind == "float" and self.bits != 32:
            raise ValueError(f"{self.name}: a float signal is 32 bits wide")
        if self.bits < 1 or self.start_bit < 0 or self.start_bit + self.bits > 64:
            raise ValueError(f"{self.name}: bits {self.start_bit}..{self.start_bit + self.bits} outside 8 bytes")


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """One CANSimple message: command id, DBC name (without the AxisN_ prefix), DLC, signals.

    sender: who sends it ("host" = the DBC's Master, "drive" = ODrive_AxisN, "both": Address).
    """

    cmd_id: int
    name: str
    length: int
    sender: Sender
    signals: tuple[Signal, ...] = ()

    def signal_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.signals)


def message_table(*specs: MessageSpec) -> Mapping[int, MessageSpec]:
    """Specs by command id; ValueError on a duplicate id or an id outside 0..31."""
    table: dict[int, MessageSpec] = {}
    for spec in specs:
        if not 0 <= spec.cmd_id <= 0x1F or spec.cmd_id in table:
            raise ValueError(f"bad or duplicate command id 0x{spec.cmd_id:02X} ({spec.name})")
        table[spec.cmd_id] = spec
    return table


def _raw(signal: Signal, value: float) -> int:
    if signal.kind == "float":
        if not math.isfinite(value) or abs(value) > _FLOAT32_MAX:
            raise ValueError(f"{signal.name} must be a finite float32, got {value!r}")
        (raw,) = _U32.unpack(_F32.pack(value))
        return int(raw)
    scaled = value / signal.scale if signal.scale != 1.0 else value
    raw = round(scaled)
    if signal.kind == "bool":
        if raw not in (0, 1):
            raise ValueError(f"{signal.name} is a flag (0 or 1), got {value!r}")
        return raw
    low, high = (-(1 << (signal.bits - 1)), (1 << (signal.bits - 1)) - 1) if signal.kind == "int" else (
        0, (1 << signal.bits) - 1)
    if not low <= raw <= high:
        raise ValueError(f"{signal.name} must be {low}..{high} (raw), got {value!r}")
    return raw & ((1 << signal.bits) - 1)


def encode_message(spec: MessageSpec, node_id: int, values: Mapping[str, float] | None = None) -> can.Message:
    """The frame of `spec` for node `node_id`; signals missing from `values` are 0.

    Raises ValueError for an unknown signal name, a value out of its signal's range, a
    non-finite float, or a node id outside 0..63.
    """
    values = dict(values or {})
    unknown = set(values) - set(spec.signal_names())
    if unknown:
        raise ValueError(f"{spec.name} has no signal {sorted(unknown)}")
    payload = 0
    for signal in spec.signals:
        payload |= _raw(signal, float(values.get(signal.name, 0))) << signal.start_bit
    return frame(node_id, spec.cmd_id, payload.to_bytes(8, "little")[: spec.length])


def decode_message(spec: MessageSpec, data: bytes | bytearray) -> dict[str, float]:
    """Signal name -> physical value of a `spec` payload; BadFrame unless exactly spec.length bytes."""
    if len(data) != spec.length:
        raise BadFrame(f"{spec.name} has {len(data)} bytes, expected {spec.length}")
    payload = int.from_bytes(bytes(data).ljust(8, b"\0"), "little")
    out: dict[str, float] = {}
    for signal in spec.signals:
        raw = (payload >> signal.start_bit) & ((1 << signal.bits) - 1)
        if signal.kind == "float":
            (value,) = _F32.unpack(_U32.pack(raw))
            out[signal.name] = float(value)
            continue
        if signal.kind == "int" and raw >= 1 << (signal.bits - 1):
            raw -= 1 << signal.bits
        out[signal.name] = raw * signal.scale if signal.scale != 1.0 else raw
    return out


def arbitration_id(node_id: int, cmd_id: int) -> int:
    """The 11-bit CAN id of command `cmd_id` (0..31) for node `node_id` (0..63)."""
    if not 0 <= node_id <= MAX_NODE_ID:
        raise ValueError(f"ODrive node id must be 0..{MAX_NODE_ID}, got {node_id}")
    if not 0 <= cmd_id <= 0x1F:
        raise ValueError(f"CANSimple command id must be 0..31, got {cmd_id}")
    return node_id << 5 | cmd_id


def frame(node_id: int, cmd_id: int, data: bytes) -> can.Message:
    """A standard-id data frame for command `cmd_id` of node `node_id`."""
    return data_frame(arbitration_id(node_id, cmd_id), data)


def request_frame(node_id: int, cmd_id: int, *, remote: bool) -> can.Message:
    """A request for a drive -> host message (Get_Version, Get_Error, ...): RTR, or an empty data frame.

    ODrive's 0.6 docs prefer RTR (an empty data frame can collide with the reply); ODrive's own
    Python examples send the empty data frame, which adapters without RTR support can send.
    """
    return can.Message(
        arbitration_id=arbitration_id(node_id, cmd_id),
        is_remote_frame=remote,
        dlc=0,
        is_extended_id=False,
    )
