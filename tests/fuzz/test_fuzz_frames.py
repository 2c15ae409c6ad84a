"""Every frame decoder on arbitrary bytes: only the documented error, never a non-finite value.

ODrive CANSimple and CiA 402 (SDO, PDO, EMCY, heartbeat) decoders raise only `BadFrame`;
RoboClaw reply decoders only `BadReply`. Then the drivers themselves: arbitrary frames on their
ids (CAN) or arbitrary reply bytes (serial) never raise out of a port, never become a
non-finite feedback value, and never make a driver send a non-finite or out-of-range setpoint.
"""

from __future__ import annotations

import contextlib
import math
import struct
import uuid
from collections.abc import Callable
from typing import Any

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.base import WheelFeedback
from drivers.can_port import BadFrame, CanPort
from drivers.cia402 import Cia402Drive
from drivers.cia402 import frames as cia402_frames
from drivers.odrive import OdriveAxis
from drivers.odrive import frames as odrive_frames
from drivers.roboclaw import RoboclawMotor, RoboclawPort
from drivers.roboclaw import protocol as rc
from drivers.roboclaw.transport import InProcessTransport
from tests.fuzz.helpers import FUZZ_DEPTHS, fuzz

PAYLOADS = st.binary(min_size=0, max_size=12)
ADDRESS = 0x80

CAN_DECODERS: list[tuple[str, Callable[[bytes], Any]]] = [
    ("odrive heartbeat", odrive_frames.decode_heartbeat),
    ("odrive encoder estimates", odrive_frames.decode_encoder_estimates),
    ("cia402 sdo answer", cia402_frames.decode_sdo_answer),
    ("cia402 emcy", cia402_frames.decode_emcy),
    ("cia402 heartbeat", cia402_frames.decode_heartbeat),
    ("cia402 tpdo status", cia402_frames.decode_tpdo_status),
    ("cia402 tpdo feedback", cia402_frames.decode_tpdo_feedback),
]


def _finite_values(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, tuple):
        return all(_finite_values(v) for v in value)
    return True


@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
@pytest.mark.parametrize(("name", "decode"), CAN_DECODERS, ids=[n for n, _ in CAN_DECODERS])
def test_can_frame_decoders_raise_only_bad_frame_and_return_finite_values(
    examples: int, name: str, decode: Callable[[bytes], Any]
) -> None:
    @given(PAYLOADS)
    def prop(data: bytes) -> None:
        try:
            value = decode(data)
        except BadFrame:
            return
        assert _finite_values(value), (name, data, value)

    fuzz(prop, examples)


def _roboclaw_decoders() -> list[tuple[str, Callable[[bytes], Any]]]:
    return [
        ("ack", rc.check_ack),
        ("encoder M1", lambda r: rc.decode_encoder(ADDRESS, rc.CMD_READ_ENCODER_M1, r)),
        ("encoder pair", lambda r: rc.decode_encoder_pair(ADDRESS, r)),
        ("ispeeds", lambda r: rc.decode_speed_pair(ADDRESS, rc.CMD_READ_ISPEEDS, r)),
        ("status", lambda r: rc.decode_status(ADDRESS, r)),
        ("version", lambda r: rc.decode_version(ADDRESS, r)),
    ]


def _with_valid_crc(command: int) -> st.SearchStrategy[bytes]:
    """Arbitrary data behind a correct CRC: the decoders must cope with any value, not just bad CRCs."""
    def seal(data: bytes) -> bytes:
        return data + rc.crc16(data, rc.crc16(bytes((ADDRESS, command)))).to_bytes(2, "big")

    return st.binary(max_size=50).map(seal)


@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
@pytest.mark.parametrize(("name", "decode"), _roboclaw_decoders(), ids=[n for n, _ in _roboclaw_decoders()])
def test_roboclaw_reply_decoders_raise_only_bad_reply(examples: int, name: str, decode: Callable[[bytes], Any]) -> None:
    commands = {"encoder M1": 16, "encoder pair": 78, "ispeeds": 79, "status": 90, "version": 21, "ack": 0}

    @given(st.one_of(st.binary(max_size=60), _with_valid_crc(commands[name])))
    def prop(reply: bytes) -> None:
        with contextlib.suppress(rc.BadReply):
            decode(reply)

    fuzz(prop, examples)


# ------------------------------------------------------------------------ the drivers on arbitrary frames
def _check_feedback(fb: WheelFeedback | None) -> None:
    if fb is not None:
        assert math.isfinite(fb.angle_rad) and math.isfinite(fb.speed_rad_s) and math.isfinite(fb.stamp_s)


# Mostly the drives' own ids (CiA 402 node 1: TPDO1/2, SDO, heartbeat, EMCY; ODrive node 3: every
# CANSimple command), sometimes any id.
DRIVE_IDS = [0x181, 0x281, 0x581, 0x701, 0x081, *range(3 << 5, (3 << 5) + 32)]
FRAME = st.tuples(st.one_of(st.sampled_from(DRIVE_IDS), st.integers(0, 0x7FF)), st.binary(max_size=8))


@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_can_drivers_take_arbitrary_frames_without_errors_or_non_finite_values(examples: int) -> None:
    @given(st.lists(FRAME, max_size=40), st.floats(-50.0, 50.0))
    def prop(frames: list[tuple[int, bytes]], speed_rad_s: float) -> None:
        channel = f"fuzz-{uuid.uuid4().hex}"
        wire = can.Bus(interface="virtual", channel=channel)
        port = CanPort(can.Bus(interface="virtual", channel=channel))
        try:
            drives: list[Any] = [Cia402Drive("right", port, 1), OdriveAxis("left", port, 3)]
            for d in drives:
                d.request_enable(0.0)
            while wire.recv(0) is not None:
                pass
            for k, (can_id, data) in enumerate(frames):
                wire.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
                now_s = k * 0.01
                port.poll(now_s)
                for d in drives:
                    d.set_wheel_speed(speed_rad_s, now_s)
                    _check_feedback(d.feedback())
                    st_ = d.status()
                    assert isinstance(st_.error_code, int) and isinstance(st_.error_text, str)
                port.end_cycle(now_s)
            assert port.counters()["handler_errors"] == 0  # only BadFrame, never a bug
            while (msg := wire.recv(0)) is not None:  # every frame the drivers sent
                if msg.arbitration_id == 0x201 and len(msg.data) == 6:  # CiA 402 RPDO1
                    _, target = struct.unpack("<Hi", msg.data)
                    assert abs(target) <= abs(speed_rad_s) * 4096 / (2 * math.pi) + 1
                if msg.arbitration_id == (3 << 5 | 0x0D):  # ODrive Set_Input_Vel
                    vel, torque = struct.unpack("<ff", msg.data)
                    assert math.isfinite(vel) and math.isfinite(torque)
        finally:
            port.close()
            wire.shutdown()

    fuzz(prop, examples, scale=0.5)


@pytest.mark.parametrize("examples", FUZZ_DEPTHS)
def test_the_roboclaw_driver_takes_arbitrary_replies_without_errors_or_non_finite_values(examples: int) -> None:
    version = b"USB Roboclaw 2x15a v4.2.8\n\0"

    @given(st.lists(st.binary(max_size=12), min_size=1, max_size=60), st.floats(-50.0, 50.0))
    def prop(replies: list[bytes], speed_rad_s: float) -> None:
        pending = list(replies)
        speeds: list[tuple[int, int]] = []

        def handle(request: bytes) -> bytes:
            if request[1] == 21:  # identity is not what this test fuzzes: let it pass
                return version + rc.crc16(version, rc.crc16(request[:2])).to_bytes(2, "big")
            if request[1] == 37:
                speeds.append(struct.unpack(">ii", request[2:10]))
            return pending.pop(0) if pending else b""

        port = RoboclawPort(InProcessTransport(handle, 115200), 115200, threaded=False)
        right = RoboclawMotor("right", port, ADDRESS, "M1", 4096)
        left = RoboclawMotor("left", port, ADDRESS, "M2", 4096, direction=-1)
        try:
            for k in range(len(replies) // 3 + 1):
                now_s = k * 0.01
                port.poll(now_s)
                if k == 0:
                    right.request_enable(now_s)
                    left.request_enable(now_s)
                for m in (right, left):
                    m.set_wheel_speed(speed_rad_s, now_s)
                    _check_feedback(m.feedback())
                port.end_cycle(now_s)
            assert port.counters()["serial_io_errors"] == 0  # no exception escaped the exchange
            limit = abs(speed_rad_s) * 4096 / (2 * math.pi) + 1
            assert all(abs(a) <= limit and abs(b) <= limit for a, b in speeds)
        finally:
            port.close()

    fuzz(prop, examples, scale=0.5)
