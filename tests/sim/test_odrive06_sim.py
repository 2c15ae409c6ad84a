"""The emulated ODrive 0.6 axis: bytes in, state and bytes out; then through SimRobot on a virtual bus.

Frames are written here by hand from the 0.6.10 DBC layout (tests never import drivers/); the
0.6.10 DBC itself checks the emulator's heartbeat, version and error frames when present.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest

from sim_bus.odrive.axis import AxisSettings
from sim_bus.odrive.axis06 import Odrive06Mount, OdriveAxis06Sim
from sim_bus.odrive.endpoints06 import endpoints_for, flat_endpoints_document
from sim_bus.robot import SimParams
from tests.odrive_dbcs import DBC_06
from tests.sim.conftest import (
    CLEAR_ERRORS,
    CLOSED_LOOP,
    ESTOP,
    IDLE,
    SET_AXIS_STATE,
    SET_INPUT_VEL,
    SET_LIMITS,
    closed_loop,
    frame,
    input_vel,
)

NODE = 3
GET_VERSION, GET_ERROR, RX_SDO, TX_SDO = 0x00, 0x03, 0x04, 0x05
WATCHDOG, ESTOP_BIT, DRV_FAULT = 0x0100_0000, 0x0200_0000, 0x20
SUCCESS, BUSY, DISARMED = 0, 1, 3


def make_axis(fw: tuple[int, int, int] = (0, 6, 10), product: str = "s1", **settings: Any) -> OdriveAxis06Sim:
    mount = Odrive06Mount(node_id=NODE, gear_ratio=2.0, direction=-1, product=product, fw_version=fw)
    return OdriveAxis06Sim("right", mount, AxisSettings(**settings))


def send(axis: OdriveAxis06Sim, cmd: int, data: bytes = b"", t_s: float = 0.0, *, remote: bool = False) -> bool:
    return axis.handle_frame(NODE << 5 | cmd, data, t_s, is_remote_frame=remote)


def arm(axis: OdriveAxis06Sim, t_s: float = 0.0) -> None:
    send(axis, SET_AXIS_STATE, struct.pack("<I", CLOSED_LOOP), t_s)


def heartbeat(axis: OdriveAxis06Sim) -> tuple[int, int, int, int, int]:
    values: tuple[int, int, int, int, int] = struct.unpack("<IBBBB", axis.heartbeat_payload())
    return values


def test_a_fresh_axis_sends_the_0_6_heartbeat_layout() -> None:
    axis = make_axis()
    # error 0, IDLE, procedure SUCCESS, trajectory done (byte 6 bit 0), byte 7 unused: as a captured 0.6 idle frame
    assert axis.heartbeat_payload() == bytes.fromhex("0000000001000100")


@pytest.mark.parametrize("remote", [True, False])
def test_get_version_answers_a_remote_or_empty_request_with_product_line_and_firmware(remote: bool) -> None:
    axis = make_axis(product="micro", fw=(0, 6, 11))
    assert send(axis, GET_VERSION, remote=remote)
    assert axis.take_replies() == [(NODE << 5 | GET_VERSION, bytes([2, 6, 1, 0, 0, 6, 11, 0]))]
    assert axis.take_replies() == []
    send(axis, GET_VERSION, bytes(8))  # another node's 8-byte reply on our id: not a request
    assert axis.take_replies() == [] and axis.counters["foreign"] == 1


def test_errors_latch_in_the_disarm_reason_until_clear_errors() -> None:
    axis = make_axis()
    arm(axis)
    axis.raise_error(DRV_FAULT)
    assert not axis.armed and heartbeat(axis)[:3] == (DRV_FAULT, IDLE, DISARMED)
    send(axis, GET_ERROR, remote=True)
    assert axis.take_replies() == [(NODE << 5 | GET_ERROR, struct.pack("<II", DRV_FAULT, DRV_FAULT))]
    arm(axis)
    assert not axis.armed and axis.counters["closed_loop_refused"] == 1  # latched: closed loop refused
    send(axis, CLEAR_ERRORS, b"\x00")
    assert heartbeat(axis)[:3] == (0, IDLE, SUCCESS)
    arm(axis)
    assert axis.armed


def test_estop_disarms_with_estop_requested_as_the_disarm_reason() -> None:
    axis = make_axis()
    arm(axis)
    send(axis, ESTOP)
    assert not axis.armed
    assert (axis.active_errors, axis.disarm_reason, axis.axis_error) == (0, ESTOP_BIT, ESTOP_BIT)
    send(axis, CLEAR_ERRORS, b"\x01")  # identify: the LED would blink; errors clear all the same
    assert axis.axis_error == 0 and axis.counters["identify"] == 1


def test_procedure_result_is_busy_in_closed_loop_from_0_6_11() -> None:
    old, new = make_axis(fw=(0, 6, 10)), make_axis(fw=(0, 6, 11))
    arm(old)
    arm(new)
    assert heartbeat(old)[1:3] == (CLOSED_LOOP, SUCCESS)
    assert heartbeat(new)[1:3] == (CLOSED_LOOP, BUSY)


def test_the_watchdog_is_fed_by_setpoints_and_set_axis_state_only() -> None:
    axis = make_axis(watchdog_timeout_s=0.2)
    arm(axis, 0.0)
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 1.0, 0.0), 0.15)
    send(axis, SET_LIMITS, struct.pack("<ff", 5.0, 10.0), 0.3)  # not a setpoint: does not feed
    send(axis, GET_VERSION, t_s=0.3, remote=True)  # a request does not feed either
    send(axis, CLEAR_ERRORS, b"\x00", 0.3)
    assert axis.next_event_s() == pytest.approx(0.35)
    axis.update(0.349)
    assert axis.armed
    axis.update(0.35)
    assert not axis.armed
    assert (axis.active_errors, axis.disarm_reason) == (WATCHDOG, WATCHDOG)
    assert heartbeat(axis)[:3] == (WATCHDOG, IDLE, DISARMED)


def sdo(opcode: int, endpoint_id: int, value: bytes = b"") -> bytes:
    return struct.pack("<BHB", opcode, endpoint_id, 0) + value


def test_rx_sdo_writes_enable_the_watchdog_and_reads_answer_with_tx_sdo() -> None:
    axis = make_axis(watchdog_timeout_s=0.0)  # disabled on the device
    ids = {ep.path: ep.id for ep in endpoints_for((0, 6, 10)).values()}
    timeout_id, enable_id = ids["axis0.config.watchdog_timeout"], ids["axis0.config.enable_watchdog"]
    send(axis, RX_SDO, sdo(1, timeout_id, struct.pack("<f", 0.25)))
    send(axis, RX_SDO, sdo(1, enable_id, b"\x01"))
    assert axis.take_replies() == []  # 0.6.10 does not confirm writes
    assert (axis.watchdog_enabled, axis.watchdog_timeout_s) == (True, 0.25)
    send(axis, RX_SDO, sdo(0, timeout_id))
    send(axis, RX_SDO, sdo(0, enable_id))
    tx = NODE << 5 | TX_SDO
    assert axis.take_replies() == [(tx, sdo(0, timeout_id, struct.pack("<f", 0.25))), (tx, sdo(0, enable_id, b"\x01"))]
    send(axis, RX_SDO, sdo(0, 9999))
    send(axis, RX_SDO, sdo(1, ids["vbus_voltage"], struct.pack("<f", 1.0)))  # read-only
    assert axis.take_replies() == []
    assert (axis.counters["sdo_unknown"], axis.counters["bad_value"]) == (1, 1)


def test_0_6_11_confirms_each_write_with_a_tx_sdo_without_value() -> None:
    axis = make_axis(fw=(0, 6, 11))
    ep = next(e for e in axis.endpoints.values() if e.path == "axis0.controller.config.vel_limit")
    send(axis, RX_SDO, sdo(1, ep.id, struct.pack("<f", 3.0)))
    assert axis.take_replies() == [(NODE << 5 | TX_SDO, sdo(0, ep.id))]
    assert axis.vel_limit_rev_s == 3.0


def test_endpoint_ids_move_with_the_firmware_version_and_the_document_lists_them() -> None:
    assert endpoints_for((0, 6, 10)).keys().isdisjoint(endpoints_for((0, 6, 11)).keys())
    doc = flat_endpoints_document("pro", (0, 6, 10))
    assert (doc["fw_version"], doc["hw_version"]) == ("0.6.10", "4.4.58")
    assert doc["endpoints"]["axis0.config.enable_watchdog"]["type"] == "bool"


def test_a_deaf_axis_hears_nothing_and_its_watchdog_expires(make_rig: Any) -> None:
    mount = Odrive06Mount(node_id=1, direction=-1)
    rig = make_rig(SimParams(left_axis=mount, watchdog_timeout_s=0.2))
    rig.step_to(0.0)
    rig.host.send(closed_loop(1))
    rig.step_to(0.01)
    assert rig.robot.axes["left"].armed
    rig.robot.faults.set("deaf", "left")
    for k in range(2, 40):
        rig.host.send(input_vel(1, 0.5))
        rig.step_to(k * 0.01)
    left = rig.robot.axes["left"]
    assert not left.armed and left.axis_error == WATCHDOG
    assert rig.robot.counters()["rx_deaf"] > 0


def test_replies_go_out_on_the_bus_through_sim_robot(make_rig: Any) -> None:
    rig = make_rig(SimParams(left_axis=Odrive06Mount(node_id=1, direction=-1)))
    rig.step_to(0.0)
    rig.host.send(frame(1, GET_VERSION), frame(0, GET_VERSION))  # node 0 is a 0.5 axis: ignores it
    frames = rig.step_to(0.01)
    versions = [m for m in frames if m.arbitration_id & 0x1F == GET_VERSION]
    assert [(m.arbitration_id, bytes(m.data)) for m in versions] == [(0x020, bytes([2, 5, 2, 0, 0, 6, 10, 0]))]


def test_frames_of_the_emulator_decode_with_the_0_6_10_dbc() -> None:
    import cantools

    db = cantools.database.load_file(str(DBC_06), strict=False)
    axis = make_axis(fw=(0, 6, 11))
    arm(axis)
    axis.raise_error(DRV_FAULT)
    assert db.decode_message(NODE << 5 | 0x01, axis.heartbeat_payload(), decode_choices=True) == {
        "Axis_Error": "DRV_FAULT", "Axis_State": "IDLE", "Procedure_Result": "DISARMED", "Trajectory_Done_Flag": 1}
    send(axis, GET_VERSION, remote=True)
    send(axis, GET_ERROR, remote=True)
    (_, version), (_, errors) = axis.take_replies()
    assert db.decode_message(NODE << 5, version)["Hw_Version_Major"] == 5
    assert db.decode_message(NODE << 5 | 0x03, errors, decode_choices=False) == {
        "Active_Errors": DRV_FAULT, "Disarm_Reason": DRV_FAULT}


def test_velocity_follows_as_on_0_5_with_direction_and_gear() -> None:
    axis = make_axis()
    arm(axis)
    send(axis, SET_INPUT_VEL, struct.pack("<ff", 5.0, 0.0))
    # wheel rad/s = motor rev/s * 2π * direction / gear = 5 * 2π * (-1) / 2 = -5π
    assert axis.wheel_command_rad_s == pytest.approx(-5.0 * math.pi)
    send(axis, ESTOP)
    assert axis.wheel_command_rad_s == 0.0
