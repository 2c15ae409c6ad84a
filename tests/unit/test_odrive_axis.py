"""OdriveAxis over python-can's virtual interface; the test plays the ODrive with raw struct frames."""

from __future__ import annotations

import math
import struct
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from drivers.base import WheelDrive
from drivers.can_port import CanPort
from drivers.odrive import OdriveAxis

IDLE, CLOSED_LOOP = 1, 8
WATCHDOG_0_5 = 0x800  # 0.5.x axis error WATCHDOG_TIMER_EXPIRED


@dataclass
class Rig:
    port: CanPort
    drive: can.BusABC  # the test's end of the bus, acting as the ODrive

    def sent(self) -> list[tuple[int, bytes]]:
        """Every frame the driver has sent since the last call, as (id, data)."""
        frames = []
        while (msg := self.drive.recv(timeout=0)) is not None:
            frames.append((msg.arbitration_id, bytes(msg.data)))
        return frames

    def heartbeat(self, node_id: int, axis_error: int, axis_state: int) -> None:
        self.raw((node_id << 5) | 0x01, struct.pack("<IB3x", axis_error, axis_state))

    def encoder(self, node_id: int, pos_rev: float, vel_rev_s: float) -> None:
        self.raw((node_id << 5) | 0x09, struct.pack("<ff", pos_rev, vel_rev_s))

    def raw(self, can_id: int, data: bytes, extended: bool = False) -> None:
        self.drive.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=extended))


def _rig(channel: str, frame_logger: can.Listener | None = None) -> Rig:
    drive = can.Bus(interface="virtual", channel=channel)
    return Rig(CanPort(can.Bus(interface="virtual", channel=channel), frame_logger=frame_logger), drive)


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = _rig(f"test-odrive-axis-{uuid.uuid4().hex}")
    yield r
    r.port.close()
    r.drive.shutdown()


def _armed_axis(rig: Rig, node_id: int = 1, gear_ratio: float = 1.0, direction: int = 1) -> OdriveAxis:
    axis = OdriveAxis("right", rig.port, node_id, gear_ratio=gear_ratio, direction=direction)
    axis.request_enable(0.0)
    rig.heartbeat(node_id, 0, CLOSED_LOOP)
    rig.port.poll(0.01)
    rig.sent()
    assert axis.status().armed
    return axis


def test_odrive_axis_is_a_base_wheel_drive(rig: Rig) -> None:
    assert isinstance(OdriveAxis("right", rig.port, 0), WheelDrive)


def test_request_enable_sends_velocity_passthrough_clear_errors_zero_speed_then_closed_loop(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, node_id=1)
    axis.request_enable(0.0)
    assert rig.sent() == [
        (0x02B, struct.pack("<II", 2, 1)),  # 1<<5|0x0B Set_Controller_Mode VELOCITY, PASSTHROUGH
        (0x038, b""),  # 1<<5|0x18 Clear_Errors
        (0x02D, struct.pack("<ff", 0.0, 0.0)),  # 1<<5|0x0D Set_Input_Vel 0: no stale speed on re-arm
        (0x027, struct.pack("<I4x", 8)),  # 1<<5|0x07 Set_Axis_State CLOSED_LOOP_CONTROL
    ]


def test_status_is_unknown_and_unarmed_before_any_heartbeat(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, node_id=1)
    axis.request_enable(0.0)
    status = axis.status()
    assert (status.armed, status.state, status.error_code, status.alive_stamp_s) == (False, "UNKNOWN", 0, None)
    assert axis.feedback() is None


def test_armed_only_after_a_closed_loop_heartbeat_received_after_the_request(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, node_id=1)
    rig.heartbeat(1, 0, CLOSED_LOOP)  # closed loop, but nobody asked for it
    rig.port.poll(0.1)
    assert not axis.status().armed
    axis.request_enable(0.2)
    rig.heartbeat(1, 0, IDLE)  # not yet switched
    rig.port.poll(0.3)
    assert not axis.status().armed
    assert axis.status().state == "IDLE"
    rig.heartbeat(1, 0, CLOSED_LOOP)
    rig.port.poll(0.4)
    status = axis.status()
    assert (status.armed, status.state, status.error_code, status.error_text) == (
        True, "CLOSED_LOOP_CONTROL", 0, "")
    assert status.alive_stamp_s == 0.4  # the poll time of the heartbeat


def test_a_watchdog_fault_disarms_and_a_later_closed_loop_heartbeat_does_not_rearm(rig: Rig) -> None:
    axis = _armed_axis(rig)
    rig.heartbeat(1, WATCHDOG_0_5, IDLE)
    rig.port.poll(1.0)
    status = axis.status()
    assert (status.armed, status.state, status.error_code) == (False, "IDLE", 0x800)
    assert status.error_text == "WATCHDOG_TIMER_EXPIRED"
    rig.heartbeat(1, 0, CLOSED_LOOP)  # e.g. someone else re-enabled it: we re-arm deliberately only
    rig.port.poll(1.1)
    assert not axis.status().armed
    assert axis.status().error_text == ""


def test_closed_loop_with_an_error_bit_is_not_armed(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, node_id=1)
    axis.request_enable(0.0)
    rig.heartbeat(1, 0x40, CLOSED_LOOP)  # MOTOR_FAILED
    rig.port.poll(0.1)
    assert not axis.status().armed
    assert axis.status().error_text == "MOTOR_FAILED"


@pytest.mark.parametrize(
    ("gear_ratio", "direction", "wheel_rad_s", "motor_rev_s"),
    [
        (1.0, 1, 2 * math.pi, 1.0),  # one wheel turn per second = one motor turn per second
        (10.0, 1, 2 * math.pi, 10.0),  # 1 wheel rev/s * 10 motor rev per wheel rev
        (10.0, -1, 2 * math.pi, -10.0),  # mirrored mounting flips the sign
        (4.0, -1, -math.pi, 2.0),  # -0.5 wheel rev/s * 4 * -1
    ],
)
def test_set_wheel_speed_converts_rad_s_to_motor_rev_s_with_gear_and_direction(
    rig: Rig, gear_ratio: float, direction: int, wheel_rad_s: float, motor_rev_s: float
) -> None:
    axis = _armed_axis(rig, gear_ratio=gear_ratio, direction=direction)
    axis.set_wheel_speed(wheel_rad_s, 1.0)
    [(can_id, data)] = rig.sent()
    assert can_id == 0x02D  # 1<<5|0x0D
    vel, torque_ff = struct.unpack("<ff", data)
    assert vel == pytest.approx(motor_rev_s, rel=1e-7)
    assert torque_ff == 0.0


@pytest.mark.parametrize("direction", [1, -1])
def test_feedback_converts_motor_rev_to_wheel_rad_from_the_first_reading(rig: Rig, direction: int) -> None:
    axis = OdriveAxis("left", rig.port, node_id=2, gear_ratio=10.0, direction=direction)
    rig.encoder(2, 3.0, 0.0)  # origin
    rig.port.poll(0.5)
    first = axis.feedback()
    assert first is not None
    assert (first.angle_rad, first.speed_rad_s, first.stamp_s) == (0.0, 0.0, 0.5)
    rig.encoder(2, 8.0, 20.0)
    rig.port.poll(0.6)
    fb = axis.feedback()
    assert fb is not None
    # (8 - 3) motor rev / 10 = 0.5 wheel rev = pi rad; 20 rev/s / 10 = 2 wheel rev/s = 4 pi rad/s
    assert fb.angle_rad == pytest.approx(direction * math.pi, rel=1e-12)
    assert fb.speed_rad_s == pytest.approx(direction * 4 * math.pi, rel=1e-12)
    assert fb.stamp_s == 0.6


@pytest.mark.parametrize("origin_rev", [1e5, -1e5, 3e6])
def test_wheel_angle_keeps_every_float32_step_far_from_zero(rig: Rig, origin_rev: float) -> None:
    axis = OdriveAxis("right", rig.port, node_id=1)
    # The float32 step (ulp) at |pos|: 2**(floor(log2|pos|) - 23) rev; 1e5 -> 2**-7, 3e6 -> 2**-2.
    ulp_rev = 2.0 ** (math.floor(math.log2(abs(origin_rev))) - 23)
    rig.encoder(1, origin_rev, 0.0)
    rig.port.poll(0.0)
    rig.encoder(1, origin_rev + ulp_rev, 0.0)  # exactly one float32 step further
    rig.port.poll(0.01)
    fb = axis.feedback()
    assert fb is not None
    assert fb.angle_rad == ulp_rev * 2 * math.pi  # exact: one step, no float32 rounding of the difference
    rig.encoder(1, origin_rev + 1000 * ulp_rev, 0.0)
    rig.port.poll(0.02)
    fb = axis.feedback()
    assert fb is not None
    assert fb.angle_rad == 1000 * ulp_rev * 2 * math.pi


def test_bad_frames_are_counted_and_leave_feedback_and_status_unchanged(rig: Rig) -> None:
    axis = _armed_axis(rig)
    rig.encoder(1, 2.0, 1.0)
    rig.port.poll(0.1)
    good_feedback, good_status = axis.feedback(), axis.status()
    rig.raw(0x021, struct.pack("<IB", 0x800, IDLE))  # heartbeat of 5 bytes instead of 8
    rig.raw(0x029, struct.pack("<ff", math.nan, 1.0))  # NaN position
    rig.raw(0x029, struct.pack("<ff", 1.0, math.inf))  # infinite speed
    rig.raw(0x029, struct.pack("<f", 1.0))  # 4 bytes instead of 8
    rig.port.poll(0.2)
    assert axis.feedback() == good_feedback
    assert axis.status() == good_status
    assert axis.counters()["bad_frames"] == 4
    assert rig.port.counters()["bad_frames"] == 4


def test_other_nodes_unknown_commands_and_extended_ids_are_ignored(rig: Rig) -> None:
    axis = _armed_axis(rig)
    before = rig.port.counters()["ignored_frames"]
    rig.heartbeat(2, WATCHDOG_0_5, IDLE)  # node 2's heartbeat: not this axis
    rig.encoder(2, 50.0, 5.0)
    rig.raw(0x034, struct.pack("<ff", 2.0, 1.0))  # 1<<5|0x14 Get_Iq: not handled
    rig.raw(0x021, struct.pack("<IB3x", WATCHDOG_0_5, IDLE), extended=True)  # 29-bit id 0x21
    rig.port.poll(0.5)
    assert axis.status().armed
    assert axis.feedback() is None
    assert rig.port.counters()["ignored_frames"] - before == 4
    assert axis.counters()["bad_frames"] == 0


def test_two_axes_on_one_port_each_take_only_their_own_frames(rig: Rig) -> None:
    right = OdriveAxis("right", rig.port, node_id=0)
    left = OdriveAxis("left", rig.port, node_id=1, direction=-1)
    rig.encoder(0, 0.0, 1.0)
    rig.encoder(1, 0.0, 1.0)
    rig.heartbeat(1, 0x4000, IDLE)  # ESTOP_REQUESTED on the left only
    rig.port.poll(0.0)
    right_fb, left_fb = right.feedback(), left.feedback()
    assert right_fb is not None and left_fb is not None
    assert right_fb.speed_rad_s == pytest.approx(2 * math.pi)  # 1 rev/s
    assert left_fb.speed_rad_s == pytest.approx(-2 * math.pi)  # mirrored
    assert right.status().state == "UNKNOWN"
    assert left.status().error_text == "ESTOP_REQUESTED"


def test_disable_sends_zero_speed_then_idle_and_disarms(rig: Rig) -> None:
    axis = _armed_axis(rig)
    axis.disable(1.0)
    assert rig.sent() == [
        (0x02D, struct.pack("<ff", 0.0, 0.0)),  # Set_Input_Vel 0
        (0x027, struct.pack("<I4x", 1)),  # Set_Axis_State IDLE
    ]
    assert not axis.status().armed
    rig.heartbeat(1, 0, CLOSED_LOOP)  # still closed loop before the drive acts on IDLE
    rig.port.poll(1.01)
    assert not axis.status().armed


def test_estop_and_clear_errors_send_their_empty_frames(rig: Rig) -> None:
    axis = _armed_axis(rig)
    axis.estop(2.0)
    assert not axis.status().armed
    axis.clear_errors(2.1)
    assert rig.sent() == [(0x022, b""), (0x038, b"")]  # 1<<5|0x02 Estop, 1<<5|0x18 Clear_Errors


def test_non_finite_wheel_speed_is_refused_and_nothing_is_sent(rig: Rig) -> None:
    axis = _armed_axis(rig)
    with pytest.raises(ValueError):
        axis.set_wheel_speed(math.nan, 1.0)
    assert rig.sent() == []


def test_forget_commands_sends_nothing(rig: Rig) -> None:
    axis = _armed_axis(rig)
    axis.forget_commands()
    assert rig.sent() == []


def test_a_refused_send_is_counted_by_the_axis_and_the_port(rig: Rig) -> None:
    axis = _armed_axis(rig)
    rig.port.bus.shutdown()
    axis.set_wheel_speed(1.0, 1.0)
    assert axis.counters()["send_failures"] == 1
    assert rig.port.counters()["send_errors"] == 1


def test_second_axis_with_the_same_node_id_is_refused(rig: Rig) -> None:
    OdriveAxis("right", rig.port, node_id=1)
    with pytest.raises(ValueError):
        OdriveAxis("left", rig.port, node_id=1)


@pytest.mark.parametrize(
    ("node_id", "gear_ratio", "direction"), [(64, 1.0, 1), (1, 0.0, 1), (1, math.nan, 1), (1, 1.0, 0)]
)
def test_invalid_axis_parameters_are_refused(rig: Rig, node_id: int, gear_ratio: float, direction: int) -> None:
    with pytest.raises(ValueError):
        OdriveAxis("right", rig.port, node_id, gear_ratio=gear_ratio, direction=direction)


@pytest.mark.parametrize("suffix", [".asc", ".csv"])
def test_can_log_holds_frames_of_both_directions(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"run{suffix}"
    rig = _rig(f"test-odrive-log-{uuid.uuid4().hex}", frame_logger=can.Logger(path))
    try:
        axis = OdriveAxis("right", rig.port, node_id=1)
        axis.request_enable(0.0)  # 4 frames out
        rig.heartbeat(1, 0, CLOSED_LOOP)  # 2 frames in
        rig.encoder(1, 1.0, 0.5)
        rig.port.poll(0.01)
        axis.set_wheel_speed(1.0, 0.02)  # 1 frame out
    finally:
        rig.port.close()  # stops the logger: flushes and closes the file
        rig.drive.shutdown()
    with can.LogReader(path) as reader:
        logged = [(m.arbitration_id, bytes(m.data), m.is_rx) for m in reader]
    ids = [can_id for can_id, _, _ in logged]
    assert ids == [0x02B, 0x038, 0x02D, 0x027, 0x021, 0x029, 0x02D]
    assert logged[5][1] == struct.pack("<ff", 1.0, 0.5)
    if suffix == ".asc":  # the CSV format has no direction column
        assert [is_rx for _, _, is_rx in logged] == [False] * 4 + [True] * 2 + [False]


def test_bus_voltage_is_asked_only_on_request_and_read_from_the_reply(rig: Rig) -> None:
    axis = _armed_axis(rig, node_id=1)
    assert axis.bus_voltage_v is None
    axis.request_bus_voltage(0.1)
    rig.port.poll(0.01)
    sent = []
    while (msg := rig.drive.recv(timeout=0)) is not None:
        sent.append((msg.arbitration_id, msg.is_remote_frame, bytes(msg.data)))
    assert sent == [(0x037, True, b"")]  # 1<<5|0x17 Get_Bus_Voltage_Current, a remote request
    rig.raw(0x037, b"")  # another host's request: not a reply
    rig.port.poll(0.01)
    assert axis.bus_voltage_v is None
    rig.raw(0x037, struct.pack("<ff", 11.5, 0.75))
    rig.port.poll(0.01)
    assert axis.bus_voltage_v == pytest.approx(11.5)
    rig.raw(0x037, struct.pack("<ff", math.nan, 0.0))  # a broken reply keeps the last good one
    rig.port.poll(0.01)
    assert axis.bus_voltage_v == pytest.approx(11.5) and axis.status().armed
