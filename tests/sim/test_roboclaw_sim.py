"""The emulated RoboClaw, byte by byte (packets written here from the manual; tests never import drivers/).

CRCs come from `binascii.crc_hqx(data, 0)` (CRC-CCITT poly 0x1021, init 0 = CRC-16/XMODEM).
"""

from __future__ import annotations

import binascii
import math
import os
import struct
import termios
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from sim_bus.faults import FaultParams
from sim_bus.plant import WheelParams
from sim_bus.roboclaw import (
    ChannelMount,
    PacketParser,
    PtyRoboclawServer,
    RoboclawSimParams,
    RoboclawSimRobot,
    crc16,
)

ADDR = 0x80


def crc(data: bytes) -> bytes:
    return binascii.crc_hqx(data, 0).to_bytes(2, "big")


def write(cmd: int, data: bytes = b"") -> bytes:
    body = bytes([ADDR, cmd]) + data
    return body + crc(body)


def speeds(m1: int, m2: int) -> bytes:
    return write(37, struct.pack(">ii", m1, m2))


def read(robot: RoboclawSimRobot, cmd: int) -> bytes:
    """The data of a read reply after checking its CRC (over request + data)."""
    reply = robot.handle(bytes([ADDR, cmd]))
    assert reply, f"no reply to {cmd}"
    assert reply[-2:] == crc(bytes([ADDR, cmd]) + reply[:-2])
    return reply[:-2]


def robot_with(**kwargs: object) -> RoboclawSimRobot:
    return RoboclawSimRobot(RoboclawSimParams(**kwargs))  # type: ignore[arg-type]


def test_the_sims_crc_is_crc16_xmodem() -> None:
    assert crc16(b"123456789") == 0x31C3
    assert crc16(bytes(range(256))) == binascii.crc_hqx(bytes(range(256)), 0)


def test_a_speed_command_is_acknowledged_and_drives_the_wheels() -> None:
    robot = robot_with()
    assert robot.handle(speeds(4096, -4096)) == b"\xff"
    robot.advance_to(1.0)
    # 4096 counts/s = 1 motor turn/s = 2π rad/s at gear 1; the left motor is mirrored (direction -1)
    right, left = struct.unpack(">ii", read(robot, 79))
    assert (right, left) == (4096, -4096)
    x, _, th = robot.truth_pose
    assert x == pytest.approx(2 * math.pi * 0.11) and th == pytest.approx(0.0, abs=1e-9)  # 1 s at 2π * R m/s


def test_encoder_reads_return_u32_and_status_and_both_encoders_agree() -> None:
    robot = robot_with()
    robot.handle(speeds(2048, 2048))
    robot.advance_to(1.0)
    count, status = struct.unpack(">IB", read(robot, 16))
    assert count == 2048 and status == 0
    count2, status2 = struct.unpack(">IB", read(robot, 17))
    assert count2 == 2048 and status2 == 0  # M2 turned +2048 counts: the wheel went backwards
    assert struct.unpack(">II", read(robot, 78)) == (2048, 2048)


def test_a_backward_motor_sets_the_direction_bit() -> None:
    robot = robot_with()
    robot.handle(speeds(-100, 0))
    robot.advance_to(0.5)
    _, status = struct.unpack(">IB", read(robot, 16))
    assert status & 0x02


def test_the_counter_wraps_at_32_bits_with_an_overflow_bit_cleared_by_the_read() -> None:
    robot = robot_with(start_counts=2**32 - 100)
    robot.handle(speeds(1000, 0))
    robot.advance_to(1.0)  # +1000 counts: 2**32 - 100 + 1000 = 2**32 + 900
    count, status = struct.unpack(">IB", read(robot, 16))
    assert count == 900 and status & 0x04
    _, status = struct.unpack(">IB", read(robot, 16))
    assert not status & 0x04


def test_underflow_below_zero() -> None:
    robot = robot_with()
    robot.handle(speeds(-10, 0))
    robot.advance_to(1.0)
    count, status = struct.unpack(">IB", read(robot, 16))
    assert count == 2**32 - 10 and status & 0x01


def test_a_packet_with_a_bad_crc_is_ignored_without_answer() -> None:
    robot = robot_with()
    bad = bytearray(speeds(500, 500))
    bad[-1] ^= 0xFF
    assert robot.handle(bytes(bad)) == b""
    assert robot.wheel_command_counts_s("right") == 0
    assert robot.counters()["0x80.crc_errors"] == 1


def test_the_serial_timeout_stops_both_motors_when_packets_stop() -> None:
    robot = robot_with()
    assert robot.handle(write(14, bytes([5]))) == b"\xff"  # 5 x 100 ms
    assert robot.serial_timeout_s("right") == pytest.approx(0.5)
    assert read(robot, 15) == bytes([5])
    robot.handle(speeds(1000, 1000))
    robot.advance_to(0.49)
    assert robot.wheel_command_counts_s("right") == 1000
    robot.advance_to(0.6)
    assert robot.wheel_command_counts_s("right") == 0 and robot.wheel_command_counts_s("left") == 0
    angle_at_stop = robot.plant.right.angle_rad
    robot.advance_to(1.0)
    assert robot.plant.right.angle_rad == angle_at_stop
    # 0.5 s at 1000 counts/s = 500 counts = 500 / 4096 turn
    assert angle_at_stop == pytest.approx(500 / 4096 * 2 * math.pi, rel=1e-9)


def test_without_a_serial_timeout_the_motors_keep_the_last_command() -> None:
    robot = robot_with()
    robot.handle(speeds(1000, 0))
    robot.advance_to(5.0)
    assert robot.wheel_command_counts_s("right") == 1000


def test_the_error_fault_raises_the_channels_driver_fault_bit_and_stops_its_motor() -> None:
    robot = robot_with(faults=FaultParams(error=frozenset({"left"})))
    robot.handle(speeds(1000, 1000))
    robot.advance_to(0.5)
    (bits,) = struct.unpack(">I", read(robot, 90))
    assert bits == 0x80  # M2 driver fault: left is on M2
    assert robot.plant.left.speed_rad_s == 0.0 and robot.plant.right.speed_rad_s > 0.0


def test_dropped_replies_are_lost_but_the_command_is_obeyed() -> None:
    robot = robot_with(faults=FaultParams(drop_fraction=1.0))
    assert robot.handle(speeds(1000, 0)) == b""
    assert robot.wheel_command_counts_s("right") == 1000


def test_silence_answers_nothing_but_obeys() -> None:
    robot = robot_with(faults=FaultParams(silence=frozenset({"right"})))
    assert robot.handle(speeds(1000, 0)) == b""
    assert robot.handle(bytes([ADDR, 16])) == b""
    assert robot.wheel_command_counts_s("right") == 1000


@pytest.mark.parametrize("mode", ["nan", "length"])
def test_corrupted_replies_fail_their_crc_or_come_short(mode: str) -> None:
    robot = robot_with(faults=FaultParams(corrupt_fraction=1.0, corrupt_mode=mode))  # type: ignore[arg-type]
    reply = robot.handle(bytes([ADDR, 16]))
    if mode == "length":
        assert len(reply) == 6  # one of 7 bytes missing
    else:
        assert len(reply) == 7 and reply[-2:] != crc(bytes([ADDR, 16]) + reply[:-2])


def test_a_stopped_port_answers_nothing_and_reports_itself_closed() -> None:
    robot = robot_with(faults=FaultParams(bus_stopped=True))
    assert not robot.port_open
    assert robot.handle(bytes([ADDR, 16])) == b""


def test_other_addresses_are_not_answered() -> None:
    robot = robot_with()
    assert robot.handle(bytes([0x81, 16])) == b""


def test_two_controllers_on_one_bus_answer_at_their_own_addresses() -> None:
    robot = robot_with(right=ChannelMount(address=0x80, channel="M1"),
                       left=ChannelMount(address=0x81, channel="M1", direction=-1))
    robot.handle(bytes([0x81, 37]) + struct.pack(">ii", 100, 0) + crc(bytes([0x81, 37]) + struct.pack(">ii", 100, 0)))
    assert robot.wheel_command_counts_s("left") == 100 and robot.wheel_command_counts_s("right") == 0


def test_the_gear_ratio_and_encoder_resolution_scale_counts() -> None:
    robot = robot_with(right_wheel=WheelParams(gear_ratio=10.0),
                       right=ChannelMount(channel="M1", gear_ratio=10.0, counts_per_rev=1000))
    robot.handle(speeds(10000, 0))  # 10 motor turns/s = 1 wheel turn/s
    robot.advance_to(1.0)
    assert robot.plant.right.angle_rad == pytest.approx(2 * math.pi)


def test_the_parser_discards_a_packet_interrupted_for_more_than_10_ms() -> None:
    parser = PacketParser()
    packet = speeds(1, 2)
    assert parser.feed(packet[:5], 0.0) == []
    # The first part is discarded after the 11 ms gap; the rest (starting 0x01, no address) is garbage too.
    assert parser.feed(packet[5:], 0.011) == []
    assert parser.discarded == 2
    parser.reset()
    assert parser.feed(packet[:5], 1.0) == [] and parser.feed(packet[5:], 1.009) == [packet]


# ------------------------------------------------------------------------ the pty server
@pytest.fixture
def server(tmp_path: Path) -> Iterator[PtyRoboclawServer]:
    srv = PtyRoboclawServer(robot_with(), str(tmp_path / "roboclaw"), baudrate=115200).start()
    try:
        yield srv
    finally:
        srv.stop()


def exchange(port: serial.Serial, request: bytes, n: int, timeout_s: float = 1.0) -> bytes:
    port.reset_input_buffer()
    port.write(request)
    port.timeout = timeout_s
    return bytes(port.read(n))


def test_the_pty_server_answers_a_serial_client_at_the_link(server: PtyRoboclawServer) -> None:
    with serial.Serial(server.link_path, 115200, timeout=1.0) as port:
        assert exchange(port, speeds(100, 100), 1) == b"\xff"
        reply = exchange(port, bytes([ADDR, 16]), 7)
        assert len(reply) == 7 and reply[-2:] == crc(bytes([ADDR, 16]) + reply[:-2])
    assert server.robot.speed_commands() == 1


def test_the_pty_server_closes_the_port_and_links_a_new_one_when_the_fault_clears(
    server: PtyRoboclawServer,
) -> None:
    first = server.pty_path
    with serial.Serial(server.link_path, 115200, timeout=0.2) as port:
        server.robot.faults.bus_stopped = True
        deadline = time.monotonic() + 2.0
        while os.path.lexists(server.link_path) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not os.path.lexists(server.link_path)  # the device node is gone, as when unplugged
        with pytest.raises((serial.SerialException, termios.error, OSError)):
            port.write(bytes([ADDR, 16]))
            port.read(7)
    server.robot.faults.bus_stopped = False
    deadline = time.monotonic() + 2.0
    while not os.path.lexists(server.link_path) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert server.opens == 2 and os.path.realpath(server.link_path) == server.pty_path
    assert server.pty_path is not None and first is not None
    with serial.Serial(server.link_path, 115200, timeout=1.0) as port:
        assert len(exchange(port, bytes([ADDR, 90]), 6)) == 6


def test_replies_take_the_wire_time_at_the_baud_rate(tmp_path: Path) -> None:
    # 2400 baud: a 16 read is 2 + 7 bytes = 90 bits = 37.5 ms on the line; generous bounds only
    srv = PtyRoboclawServer(robot_with(), str(tmp_path / "slow"), baudrate=2400).start()
    try:
        with serial.Serial(srv.link_path, 2400, timeout=1.0) as port:
            t0 = time.monotonic()
            assert len(exchange(port, bytes([ADDR, 16]), 7)) == 7
            assert time.monotonic() - t0 >= 0.035
    finally:
        srv.stop()
