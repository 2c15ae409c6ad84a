"""The simulator's link and reboot faults: each emulated drive reboots as after a brown-out, and the
hub drops every client, refuses connections for a while and comes back on the same port."""

from __future__ import annotations

import socket
import struct
import time
import uuid
from collections.abc import Iterator

import can
import pytest

from sim_bus.cia402 import DriveState
from sim_bus.faults import FaultInjector
from sim_bus.hub import fault_command
from sim_bus.robot import SimParams, SimRobot
from sim_bus.runner import SimServer
from tests.sim.conftest import ENCODER, HEARTBEAT, closed_loop, estimates_of, heartbeat_of, input_vel
from tests.sim.test_cia402_sim import NODE, Drive
from tests.sim.test_roboclaw_sim import read, robot_with, speeds, write


def test_a_reboot_request_is_handed_out_once_and_unknown_wheels_are_refused() -> None:
    faults = FaultInjector()
    faults.request_reboot("right")
    assert faults.take_reboots() == {"right"}
    assert faults.take_reboots() == frozenset()
    with pytest.raises(ValueError, match="unknown wheel"):
        faults.request_reboot("middle")


def test_an_odrive_reboot_comes_back_idle_without_error_and_counts_from_0() -> None:
    channel = f"test-reboot-{uuid.uuid4().hex}"
    sim_end, host = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    try:
        robot = SimRobot(SimParams(watchdog_timeout_s=0.0), sim_end)
        host.send(closed_loop(0))
        host.send(input_vel(0, 2.0))
        robot.advance_to(1.0)
        while host.recv(0) is not None:
            pass
        robot.faults.request_reboot("right")
        robot.advance_to(1.1)
        frames = []
        while (msg := host.recv(0)) is not None:
            frames.append(msg)
        beats = [heartbeat_of(m) for m in frames if m.arbitration_id == (0 << 5 | HEARTBEAT)]
        positions = [estimates_of(m)[0] for m in frames if m.arbitration_id == (0 << 5 | ENCODER)]
        assert beats and beats[-1] == (0, 1)  # no error, IDLE
        assert positions and abs(positions[-1]) < 0.05  # from 0 again (it was ~2 rev)
        assert robot.axes["right"].counters["reboots"] == 1 and robot.axes["right"].wheel_command_rad_s == 0.0
    finally:
        sim_end.shutdown()
        host.shutdown()


def test_a_cia402_reboot_sends_boot_up_and_returns_pre_operational_with_its_defaults() -> None:
    drive = Drive()
    drive.take()
    drive.configure()
    drive.enable()
    drive.motor_rev = 10.0
    position_before = struct.unpack_from("<i", drive.sync()[0x285])[0]
    assert position_before == 40960
    drive.sim.reboot(drive.motor_rev)
    assert drive.take() == [(0x700 + NODE, b"\x00")]  # boot-up
    assert drive.sim.nmt_state == 127 and drive.sim.state is DriveState.SWITCH_ON_DISABLED
    assert drive.advance(1.0) == []  # 0x1017 back to its EDS default 0: no heartbeat
    drive.configure()
    drive.motor_rev = 10.5
    assert struct.unpack_from("<i", drive.sync()[0x285])[0] == 2048  # counts from 0 where it rebooted


def test_a_roboclaw_reboot_counts_from_0_stops_and_forgets_its_serial_timeout() -> None:
    robot = robot_with()
    assert robot.handle(write(14, bytes([5]))) == b"\xff"
    assert robot.handle(speeds(4000, 4000)) == b"\xff"
    robot.advance_to(1.0)
    assert struct.unpack(">IB", read(robot, 16))[0] > 1000
    robot.faults.request_reboot("left")  # one controller serves both wheels
    robot.advance_to(1.01)
    count, _ = struct.unpack(">IB", read(robot, 16))
    assert count < 100 or count > 0xFFFFFF00  # near 0 (the wheel still coasts)
    assert read(robot, 15) == b"\x00"  # serial timeout back to its power-up value
    assert robot.wheel_command_counts_s("right") == 0


@pytest.fixture
def server() -> Iterator[SimServer]:
    srv = SimServer(SimParams(watchdog_timeout_s=0.0)).start()
    try:
        yield srv
    finally:
        srv.close()


def _refused(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
    except ConnectionRefusedError:
        return True
    return False


def test_the_hub_drops_every_client_refuses_connections_then_listens_again_on_the_same_port(
    server: SimServer,
) -> None:
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=server.port, channel="can0")
    try:
        assert bus.recv(2.0) is not None
        assert fault_command("127.0.0.1", server.port, "drop 0.6") == "ok"
        time.sleep(0.2)
        assert _refused(server.port)
        assert server.hub.client_count == 0
        with pytest.raises(OSError):  # python-can sees the dropped connection on its second send
            for _ in range(20):
                bus.send(input_vel(0, 0.0))
                time.sleep(0.02)
    finally:
        bus.shutdown()
    deadline = time.monotonic() + 3.0
    while _refused(server.port) and time.monotonic() < deadline:
        time.sleep(0.05)
    again = can.Bus(interface="socketcand", host="127.0.0.1", port=server.port, channel="can0")
    try:
        assert again.recv(2.0) is not None  # served again, same port
    finally:
        again.shutdown()


def test_hub_reboot_command_and_bad_arguments(server: SimServer) -> None:
    assert fault_command("127.0.0.1", server.port, "reboot left") == "ok"
    with pytest.raises(RuntimeError, match="unknown wheel"):
        fault_command("127.0.0.1", server.port, "reboot middle")
    with pytest.raises(RuntimeError, match="drop: expected seconds"):
        fault_command("127.0.0.1", server.port, "drop -1")
