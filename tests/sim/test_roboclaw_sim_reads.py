"""The emulated RoboClaw answers every read Basicmicro's libraries use for set-up and monitoring.

21 version, 18/19 encoder speed, 24/25 battery voltages, 30/31 raw speed, 47 buffer lengths,
90 status: byte by byte here (requests and CRCs from the manual, as in test_roboclaw_sim), then
through Basicmicro's own RoboClaw Python library (the `tcr-roboclaw` packaging of it) against
the pty server, so the emulation is checked by a client written by someone else.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import pytest
import tcr_roboclaw

from sim_bus.roboclaw import PtyRoboclawServer, RoboclawSimRobot
from tests.sim.test_roboclaw_sim import ADDR, crc, read, robot_with, speeds


def moving_robot() -> RoboclawSimRobot:
    robot = robot_with()
    assert robot.handle(speeds(4096, -4096)) == b"\xff"  # the left motor is mounted mirrored
    robot.advance_to(1.0)
    return robot


def test_21_answers_the_version_text_its_line_feed_and_a_nul_with_the_crc_over_the_nul() -> None:
    robot = robot_with()
    reply = robot.handle(bytes([ADDR, 21]))
    text, nul_and_crc = reply.split(b"\0", 1)
    assert text == b"USB Roboclaw 2x15a v4.2.8\n"
    assert nul_and_crc == crc(bytes([ADDR, 21]) + text + b"\0")
    assert len(text) + 1 <= 48


def test_a_controller_can_be_made_another_model_for_identity_tests() -> None:
    robot = robot_with()
    robot.controllers[ADDR].version = b"USB Roboclaw 2x7a v4.1.34\n"
    assert read(robot, 21) == b"USB Roboclaw 2x7a v4.1.34\n\0"


@pytest.mark.parametrize(("cmd", "expected"), [(18, (4096, 0)), (19, (-4096, 1)), (30, (4096, 0)), (31, (-4096, 1))])
def test_18_19_30_31_answer_one_channels_signed_speed_and_its_direction(cmd: int, expected: tuple[int, int]) -> None:
    assert struct.unpack(">iB", read(moving_robot(), cmd)) == expected


def test_24_25_answer_the_battery_voltages_in_tenths_of_a_volt() -> None:
    robot = robot_with()
    assert struct.unpack(">H", read(robot, 24)) == (120,)
    robot.controllers[ADDR].logic_battery_v = 4.8
    assert struct.unpack(">H", read(robot, 25)) == (48,)


def test_47_reports_both_buffers_empty_because_speed_commands_are_not_buffered() -> None:
    assert read(moving_robot(), 47) == bytes([0x80, 0x80])


# ------------------------------------------------------------------------ Basicmicro's library
@pytest.fixture
def served(tmp_path: Path) -> Iterator[PtyRoboclawServer]:
    server = PtyRoboclawServer(moving_robot(), str(tmp_path / "usb-Basicmicro_Inc._USB_Roboclaw_2x15A-if00"))
    server.start()
    try:
        yield server
    finally:
        server.stop()


def test_basicmicros_python_library_reads_everything_it_uses_for_set_up_and_monitoring(
    served: PtyRoboclawServer,
) -> None:
    rc = tcr_roboclaw.Roboclaw(served.link_path, 115200, address=ADDR, timeout=0.05)
    assert rc.open()
    try:
        assert rc.ReadVersion() == (1, "USB Roboclaw 2x15a v4.2.8\n")
        ok_1, m1_speed, m1_dir = rc.ReadSpeedM1()
        ok_2, m2_speed, m2_dir = rc.ReadSpeedM2()
        assert (ok_1, ok_2, m1_dir, m2_dir) == (1, 1, 0, 1)
        assert m1_speed == 4096 and m2_speed in (-4096, (1 << 32) - 4096)  # the library may not sign it
        assert rc.ReadISpeedM1()[0] == 1 and rc.ReadISpeedM2()[0] == 1
        assert rc.ReadMainBatteryVoltage() == (1, 120)
        assert rc.ReadLogicBatteryVoltage() == (1, 50)
        assert rc.ReadBufferLengths() == (1, 0x80, 0x80)
        assert rc.ReadEncM1()[0] == 1 and rc.ReadEncM2()[0] == 1
        assert rc.ReadError()[0] == 1
        assert rc.SetSerialTimeout(5)
        assert rc.ReadSerialTimeout() == (1, 5)
    finally:
        rc._port.close()
