"""The emulated CiA 402 drive, from raw CANopen frames written here from CiA 301 / 402 (no drivers/)."""

from __future__ import annotations

import math
import struct
import uuid
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from sim_bus.cia402 import Cia402DriveSim, Cia402Mount, DriveState
from sim_bus.faults import FaultParams
from sim_bus.plant import WheelParams
from sim_bus.robot import SimParams, SimRobot

EDS = str(Path(__file__).resolve().parents[2] / "drivers" / "eds" / "cia402_generic.eds")
NODE = 5
SDO_RX, SDO_TX, RPDO1, TPDO1, TPDO2, EMCY, HEARTBEAT = 0x605, 0x585, 0x205, 0x185, 0x285, 0x085, 0x705
SYNC, NMT = 0x080, 0x000


def sdo_write(index: int, subindex: int, value: int, size: int) -> bytes:
    """Expedited download: 0x23 / 0x2B / 0x2F for 4 / 2 / 1 bytes."""
    command = {4: 0x23, 2: 0x2B, 1: 0x2F}[size]
    data = value.to_bytes(size, "little", signed=value < 0)
    return struct.pack("<BHB", command, index, subindex) + data.ljust(4, b"\0")


def sdo_read(index: int, subindex: int = 0) -> bytes:
    return struct.pack("<BHB", 0x40, index, subindex) + bytes(4)


class Drive:
    """One emulated drive, its wheel state set by the test, and what it sent."""

    def __init__(self, **mount: object) -> None:
        self.motor_rev = 0.0
        self.wheel_rad_s = 0.0
        self.sim = Cia402DriveSim("right", Cia402Mount(node_id=NODE, eds_path=EDS, **mount),  # type: ignore[arg-type]
                                  lambda: (self.motor_rev, self.wheel_rad_s))
        self.t_s = 0.0

    def send(self, can_id: int, data: bytes = b"") -> list[tuple[int, bytes]]:
        self.sim.handle_frame(can_id, data, self.t_s)
        return self.take()

    def take(self) -> list[tuple[int, bytes]]:
        return [(i, d) for i, d, _ in self.sim.take_frames(self.t_s)]

    def advance(self, t_s: float) -> list[tuple[int, bytes]]:
        self.t_s = t_s
        self.sim.update(t_s)
        return self.take()

    def configure(self, mode: int = 9) -> None:
        """The host's bring-up: map RPDO1 = 0x6040 + 0x60FF, TPDO1 = 0x6041 + 0x6061, TPDO2 = 0x6064 + 0x606C."""
        writes = [
            (0x1400, 1, 0x80000205, 4), (0x1600, 0, 0, 1), (0x1600, 1, 0x60400010, 4), (0x1600, 2, 0x60FF0020, 4),
            (0x1600, 0, 2, 1), (0x1400, 2, 255, 1), (0x1400, 1, 0x205, 4),
            (0x1800, 1, 0xC0000185, 4), (0x1A00, 0, 0, 1), (0x1A00, 1, 0x60410010, 4), (0x1A00, 2, 0x60610008, 4),
            (0x1A00, 0, 2, 1), (0x1800, 2, 1, 1), (0x1800, 1, 0x40000185, 4),
            (0x1801, 1, 0xC0000285, 4), (0x1A01, 0, 0, 1), (0x1A01, 1, 0x60640020, 4), (0x1A01, 2, 0x606C0020, 4),
            (0x1A01, 0, 2, 1), (0x1801, 2, 1, 1), (0x1801, 1, 0x40000285, 4),
            (0x6060, 0, mode, 1), (0x1017, 0, 100, 2),
        ]
        for index, sub, value, size in writes:
            answer = self.send(SDO_RX, sdo_write(index, sub, value, size))
            assert answer == [(SDO_TX, struct.pack("<BHB", 0x60, index, sub) + bytes(4))], hex(index)
        assert self.send(NMT, bytes([0x01, NODE])) == []

    def rpdo(self, controlword: int, target: int = 0) -> None:
        assert self.send(RPDO1, struct.pack("<Hi", controlword, target)) == []

    def sync(self) -> dict[int, bytes]:
        return dict(self.send(SYNC))

    def enable(self) -> None:
        for cw in (0x06, 0x07, 0x0F):
            self.rpdo(cw)
        assert self.sim.state is DriveState.OPERATION_ENABLED


@pytest.fixture
def drive() -> Drive:
    return Drive()


def test_power_on_sends_boot_up_and_waits_pre_operational_without_heartbeat(drive: Drive) -> None:
    assert drive.take() == [(HEARTBEAT, b"\x00")]  # boot-up
    assert drive.sim.nmt_state == 127
    assert drive.advance(1.0) == []  # 0x1017 defaults to 0 in the EDS: no heartbeat
    assert drive.sim.state is DriveState.SWITCH_ON_DISABLED


def test_sdo_server_answers_from_the_eds_and_refuses_read_only_writes(drive: Drive) -> None:
    drive.take()
    # 0x1000 device type 0x00020192 (CiA 402 servo drive): 0x43 = expedited upload of 4 bytes.
    assert drive.send(SDO_RX, sdo_read(0x1000)) == [(SDO_TX, bytes.fromhex("43 00 10 00 92 01 02 00"))]
    # The statusword of SWITCH ON DISABLED with remote: 0x0240; 0x4B = 2 bytes.
    assert drive.send(SDO_RX, sdo_read(0x6041)) == [(SDO_TX, bytes.fromhex("4b 41 60 00 40 02 00 00"))]
    # Writing the read-only statusword: abort 0x06010002.
    assert drive.send(SDO_RX, sdo_write(0x6041, 0, 0, 2)) == [(SDO_TX, bytes.fromhex("80 41 60 00 02 00 01 06"))]


def test_pdo_mapping_rules_of_cia_301_are_enforced(drive: Drive) -> None:
    drive.take()
    # TPDO1 is valid by default (0x40000185): mapping it now is refused, 0x06010000.
    assert drive.send(SDO_RX, sdo_write(0x1A00, 1, 0x60640020, 4))[0][1][4:] == struct.pack("<I", 0x06010000)
    drive.send(SDO_RX, sdo_write(0x1800, 1, 0xC0000185, 4))
    drive.send(SDO_RX, sdo_write(0x1A00, 0, 0, 1))
    for sub, entry in ((1, 0x60640020), (2, 0x606C0020), (3, 0x60410010)):
        drive.send(SDO_RX, sdo_write(0x1A00, sub, entry, 4))
    # 32 + 32 + 16 = 80 bits > 64: abort 0x06040042 on the count.
    assert drive.send(SDO_RX, sdo_write(0x1A00, 0, 3, 1))[0][1][4:] == struct.pack("<I", 0x06040042)
    # 0x6502 (supported drive modes) is not PDO-mappable: 0x06040041.
    drive.send(SDO_RX, sdo_write(0x1A00, 1, 0x65020020, 4))
    assert drive.send(SDO_RX, sdo_write(0x1A00, 0, 1, 1))[0][1][4:] == struct.pack("<I", 0x06040041)


def test_modes_other_than_pv_and_csv_are_refused(drive: Drive) -> None:
    drive.take()
    assert drive.send(SDO_RX, sdo_write(0x6060, 0, 1, 1))[0][1][4:] == struct.pack("<I", 0x06090030)


def test_pdos_run_only_when_operational_and_sync_answers_with_the_mapped_tpdos(drive: Drive) -> None:
    drive.take()
    drive.configure()
    drive.motor_rev = 1.5
    drive.wheel_rad_s = 2.0
    out = drive.sync()
    # TPDO1: statusword 0x0240, mode display 9. TPDO2: floor(1.5 * 4096) = 6144 = 0x1800;
    # 2 rad/s / 2π * 4096 = 1303.8 -> 1304 = 0x0518.
    assert out == {TPDO1: bytes.fromhex("40 02 09"), TPDO2: bytes.fromhex("00 18 00 00 18 05 00 00")}
    drive.send(NMT, bytes([0x80, NODE]))  # back to pre-operational: no PDOs
    assert drive.sync() == {}
    drive.rpdo(0x06)
    assert drive.sim.state is DriveState.SWITCH_ON_DISABLED


def test_controlwords_walk_the_402_state_machine_and_csv_takes_the_target_at_sync(drive: Drive) -> None:
    drive.take()
    drive.configure()
    states = []
    for cw in (0x06, 0x07, 0x0F):
        drive.rpdo(cw)
        states.append(drive.sim.statusword & 0x6F)
    assert states == [0x21, 0x23, 0x27]  # READY TO SWITCH ON, SWITCHED ON, OPERATION ENABLED
    drive.rpdo(0x0F, 4096)  # 1 motor rev/s
    assert drive.sim.wheel_command_rad_s == 0.0  # csv: not before the SYNC
    drive.sync()
    assert drive.sim.wheel_command_rad_s == pytest.approx(2 * math.pi)  # 1 rev/s at gear 1
    drive.rpdo(0x00)  # disable voltage (transition 9)
    assert drive.sim.state is DriveState.SWITCH_ON_DISABLED
    assert drive.sim.wheel_command_rad_s == 0.0


def test_gear_and_direction_apply_between_counts_and_wheel_speed() -> None:
    d = Drive(gear_ratio=4.0, direction=-1, counts_per_rev=1000)
    d.take()
    d.configure()
    d.enable()
    d.rpdo(0x0F, -2000)  # -2 motor rev/s
    d.sync()
    # wheel = -2 rev/s * 2π * (-1) / 4 = +π rad/s.
    assert d.sim.wheel_command_rad_s == pytest.approx(math.pi)
    d.motor_rev = 0.25  # plant: gear applied, direction not -> position -250 counts
    d.wheel_rad_s = math.pi
    fb = d.sync()[TPDO2]
    assert struct.unpack("<ii", fb) == (-250, -2000)


def test_quick_stop_ramps_the_demand_down_then_switches_on_disabled() -> None:
    d = Drive()
    d.take()
    d.configure()
    d.send(SDO_RX, sdo_write(0x6085, 0, 40960, 4))  # quick-stop deceleration 10 rev/s²
    d.enable()
    d.rpdo(0x0F, 4096)
    d.sync()
    d.rpdo(0x02)  # quick stop: 1 rev/s at 10 rev/s² takes 0.1 s
    assert d.sim.state is DriveState.QUICK_STOP_ACTIVE
    d.advance(0.05)
    assert d.sim.vel_setpoint_rev_s == pytest.approx(0.5)
    d.advance(0.1)
    assert d.sim.state is DriveState.SWITCH_ON_DISABLED  # option code 2
    assert d.sim.vel_setpoint_rev_s == 0.0


def test_profile_velocity_ramps_at_the_profile_acceleration() -> None:
    d = Drive()
    d.take()
    d.configure(mode=3)
    d.send(SDO_RX, sdo_write(0x6083, 0, 8192, 4))  # 2 rev/s²
    d.enable()
    d.rpdo(0x0F, 4096)
    d.advance(0.25)
    assert d.sim.vel_setpoint_rev_s == pytest.approx(0.5)  # 2 rev/s² * 0.25 s
    d.advance(1.0)
    assert d.sim.vel_setpoint_rev_s == pytest.approx(1.0)


def test_heartbeat_producer_follows_0x1017_and_reports_the_nmt_state(drive: Drive) -> None:
    drive.take()
    drive.configure()  # 0x1017 = 100 ms, written at t = 0
    beats = [f for t in (0.05, 0.1, 0.15, 0.2, 0.3) for f in drive.advance(t)]
    assert beats == [(HEARTBEAT, b"\x05")] * 3  # at 0.1, 0.2, 0.3 s; operational


def test_missing_master_heartbeat_faults_an_enabled_drive_with_emcy_8130(drive: Drive) -> None:
    drive.take()
    drive.configure()
    drive.send(SDO_RX, sdo_write(0x1016, 1, (127 << 16) | 250, 4))
    drive.enable()
    drive.send(0x77F, b"\x05")  # monitoring starts with the first heartbeat of node 127
    assert [f for f in drive.advance(0.24) if f[0] == EMCY] == []
    assert drive.sim.state is DriveState.OPERATION_ENABLED
    out = [f for f in drive.advance(0.26) if f[0] == EMCY]
    # EMCY 0x8130, error register 0x11 (generic | communication), 5 zero bytes.
    assert out == [(EMCY, bytes.fromhex("30 81 11 00 00 00 00 00"))]
    assert drive.sim.state is DriveState.FAULT


def test_an_injected_error_faults_with_emcy_and_a_reset_works_only_once_it_is_gone(drive: Drive) -> None:
    drive.take()
    drive.configure()
    drive.enable()
    drive.sim.set_fault(True)
    assert drive.take() == [(EMCY, bytes.fromhex("10 23 03 00 00 00 00 00"))]  # 0x2310, register 0x03
    assert drive.sim.statusword & 0x4F == 0x08
    drive.rpdo(0x00)
    assert drive.send(RPDO1, struct.pack("<Hi", 0x80, 0)) == [(EMCY, bytes.fromhex("10 23 03 00 00 00 00 00"))]
    assert drive.sim.state is DriveState.FAULT  # refused while in force
    drive.sim.set_fault(False)
    drive.rpdo(0x00)
    assert drive.send(RPDO1, struct.pack("<Hi", 0x80, 0)) == [(EMCY, bytes(8))]  # EMCY "error reset"
    assert drive.sim.state is DriveState.SWITCH_ON_DISABLED
    assert drive.send(SDO_RX, sdo_read(0x603F)) == [(SDO_TX, bytes.fromhex("4b 3f 60 00 00 00 00 00"))]


def test_nmt_reset_node_restores_the_eds_defaults_and_boots_again(drive: Drive) -> None:
    drive.take()
    drive.configure()
    assert drive.send(NMT, bytes([0x81, 0])) == [(HEARTBEAT, b"\x00")]  # broadcast reset: boot-up
    assert drive.sim.nmt_state == 127
    assert drive.send(SDO_RX, sdo_read(0x1017)) == [(SDO_TX, bytes.fromhex("4b 17 10 00 00 00 00 00"))]


# ------------------------------------------------------------------------------- inside SimRobot
@pytest.fixture
def robot_pair() -> Iterator[tuple[SimRobot, can.BusABC]]:
    channel = f"cia402-sim-{uuid.uuid4().hex}"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    host = can.Bus(interface="virtual", channel=channel)
    params = SimParams(
        right_wheel=WheelParams(), left_wheel=WheelParams(),
        right_axis=Cia402Mount(node_id=1, eds_path=EDS), left_axis=Cia402Mount(node_id=2, eds_path=EDS, direction=-1),
        faults=FaultParams(),
    )
    robot = SimRobot(params, sim_bus)
    try:
        yield robot, host
    finally:
        host.shutdown()
        sim_bus.shutdown()


def drain(bus: can.BusABC) -> list[can.Message]:
    out = []
    while (m := bus.recv(0)) is not None:
        out.append(m)
    return out


def start_both(robot: SimRobot, host: can.BusABC) -> None:
    """Pre-configured enough for feedback: map TPDO2 of both nodes, start them."""
    for node in (1, 2):
        for index, sub, value, size in ((0x1801, 1, 0xC0000280 + node, 4), (0x1A01, 0, 0, 1),
                                        (0x1A01, 1, 0x60640020, 4), (0x1A01, 2, 0x606C0020, 4), (0x1A01, 0, 2, 1),
                                        (0x1801, 2, 1, 1), (0x1801, 1, 0x40000280 + node, 4)):
            host.send(can.Message(arbitration_id=0x600 + node, data=sdo_write(index, sub, value, size),
                                  is_extended_id=False))
            robot.advance(0.001)
    host.send(can.Message(arbitration_id=0, data=bytes([0x01, 0]), is_extended_id=False))
    robot.advance(0.001)
    drain(host)


def test_sync_broadcast_reaches_both_drives_of_the_robot(robot_pair: tuple[SimRobot, can.BusABC]) -> None:
    robot, host = robot_pair
    start_both(robot, host)
    host.send(can.Message(arbitration_id=SYNC, data=b"", is_extended_id=False))
    robot.advance(0.01)
    assert sorted(m.arbitration_id for m in drain(host)) == [0x281, 0x282]


def test_silence_stops_everything_a_drive_sends(robot_pair: tuple[SimRobot, can.BusABC]) -> None:
    robot, host = robot_pair
    start_both(robot, host)
    robot.faults.set("silence", ["right"])
    host.send(can.Message(arbitration_id=SYNC, data=b"", is_extended_id=False))
    host.send(can.Message(arbitration_id=0x601, data=sdo_read(0x1000), is_extended_id=False))
    robot.advance(0.01)
    assert [m.arbitration_id for m in drain(host)] == [0x282]


def test_nan_corruption_of_integer_feedback_sends_the_tpdo_one_byte_short(
    robot_pair: tuple[SimRobot, can.BusABC]
) -> None:
    robot, host = robot_pair
    start_both(robot, host)
    robot.faults.set("corrupt_fraction", 1.0)  # corrupt_mode "nan" by default
    host.send(can.Message(arbitration_id=SYNC, data=b"", is_extended_id=False))
    host.send(can.Message(arbitration_id=0x601, data=sdo_read(0x1000), is_extended_id=False))
    robot.advance(0.01)
    lengths = {m.arbitration_id: len(m.data) for m in drain(host)}
    assert lengths == {0x281: 7, 0x282: 7, 0x581: 8}  # only the feedback TPDOs are eligible
    assert robot.counters()["tx_corrupted"] == 2


def test_injected_error_in_the_robot_sends_emcy_and_faults_the_drive(robot_pair: tuple[SimRobot, can.BusABC]) -> None:
    robot, host = robot_pair
    start_both(robot, host)
    robot.faults.set("error", ["left"])
    robot.advance(0.01)
    emcy = [m for m in drain(host) if m.arbitration_id == 0x082]
    assert [bytes(m.data[:3]) for m in emcy] == [bytes.fromhex("10 23 03")]
    assert robot.axes["left"].state_name == "FAULT"
    assert robot.axes["right"].state_name == "SWITCH_ON_DISABLED"
