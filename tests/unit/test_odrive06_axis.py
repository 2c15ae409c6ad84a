"""OdriveAxis on firmware 0.6 and "auto" over python-can's virtual bus; the test plays the drive with raw frames."""

from __future__ import annotations

import json
import math
import struct
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from drivers.can_port import CanPort
from drivers.odrive import ERROR_FIRMWARE_UNKNOWN, ERROR_WATCHDOG_SETUP, SAME_MEANING_CMDS, OdriveAxis
from drivers.odrive.codec06 import encode_reboot
from drivers.odrive.frames import CMD_GET_VERSION

IDLE, CLOSED_LOOP = 1, 8
SUCCESS, BUSY, DISARMED = 0, 1, 3
S1_0610 = bytes([2, 5, 2, 0, 0, 6, 10, 0])
DRV_FAULT, WATCHDOG = 0x20, 0x0100_0000


@dataclass
class Rig:
    port: CanPort
    drive: can.BusABC  # the test's end of the bus, acting as the ODrive(s)

    def sent(self) -> list[tuple[int, bytes, bool]]:
        """Every frame the driver sent since the last call, as (id, data, is_remote_frame)."""
        frames = []
        while (msg := self.drive.recv(timeout=0)) is not None:
            frames.append((msg.arbitration_id, bytes(msg.data), msg.is_remote_frame))
        return frames

    def raw(self, can_id: int, data: bytes) -> None:
        self.drive.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def heartbeat06(self, node: int, error: int, state: int, result: int = SUCCESS) -> None:
        self.raw(node << 5 | 0x01, struct.pack("<IBBBB", error, state, result, 1, 0))

    def heartbeat05(self, node: int, error: int, state: int) -> None:
        self.raw(node << 5 | 0x01, struct.pack("<IBBBB", error, state, 0, 0, 0x80))

    def version(self, node: int, data: bytes = S1_0610) -> None:
        self.raw(node << 5 | 0x00, data)

    def poll(self, now_s: float) -> None:
        self.port.poll(now_s)
        self.port.end_cycle(now_s)


@pytest.fixture
def rig() -> Iterator[Rig]:
    channel = f"test-odrive06-{uuid.uuid4().hex}"
    r = Rig(CanPort(can.Bus(interface="virtual", channel=channel)), can.Bus(interface="virtual", channel=channel))
    yield r
    r.port.close()
    r.drive.shutdown()


ZERO_SPEED = struct.pack("<ff", 0.0, 0.0)  # Set_Input_Vel 0, torque feed-forward 0


def cmds(frames: list[tuple[int, bytes, bool]]) -> list[int]:
    return [can_id & 0x1F for can_id, _, _ in frames]


# ------------------------------------------------------------------------ before the firmware is known
def test_auto_probes_first_and_configures_or_arms_nothing_before_the_firmware_is_known(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 1, firmware="auto", wheel_speed_limit_rad_s=20.0)
    axis.request_enable(0.0)
    # zero speed (the same frame on both firmwares: stops an axis left turning), then only Get_Version (RTR)
    assert rig.sent() == [(0x02D, ZERO_SPEED, False), (0x020, b"", True)]
    axis.set_wheel_speed(0.0, 0.0)  # the loop's zero of every cycle: held back too (the axis is not armed)
    rig.heartbeat06(1, 0, IDLE)
    rig.poll(0.01)
    assert rig.sent() == []
    assert axis.firmware is None
    st = axis.status()
    assert (st.armed, st.state) == (False, "IDLE")
    rig.version(1)
    rig.poll(0.02)
    sent = rig.sent()
    assert sent == [
        (0x02B, struct.pack("<II", 2, 1), False),  # Set_Controller_Mode VELOCITY, PASSTHROUGH
        (0x038, b"\x00", False),  # Clear_Errors of 0.6 (identify 0)
        (0x02D, struct.pack("<ff", 0.0, 0.0), False),  # Set_Input_Vel 0
        (0x02F, struct.pack("<ff", 20.0 / (2 * math.pi), 10.0), False),  # Set_Limits [motor rev/s], [A]
        (0x027, struct.pack("<I4x", 8), False),  # Set_Axis_State CLOSED_LOOP_CONTROL
    ]
    assert set(cmds(sent)) <= SAME_MEANING_CMDS
    assert axis.firmware == "0.6"
    axis.set_wheel_speed(1.0, 0.03)
    assert cmds(rig.sent()) == [0x0D]  # commands go out again once the arming is sent


def test_a_disable_while_detecting_still_zeroes_and_idles_and_cancels_the_arming(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 1, firmware="auto")
    axis.request_enable(0.0)
    rig.sent()
    axis.disable(0.01)
    assert cmds(rig.sent()) == [0x0D, 0x07]  # Set_Input_Vel 0, Set_Axis_State IDLE
    rig.heartbeat06(1, 0, IDLE)
    rig.version(1)
    rig.poll(0.02)
    assert 0x07 not in cmds(rig.sent())  # no arming after the disable
    assert not axis.status().armed


def test_version_request_can_be_an_empty_data_frame(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 1, firmware="auto", version_request="empty")
    axis.request_enable(0.0)
    assert rig.sent()[-1] == (0x020, b"", False)


def test_a_closed_loop_heartbeat_does_not_arm_while_the_firmware_is_unknown(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 1, firmware="auto")
    axis.request_enable(0.0)
    rig.heartbeat05(1, 0, CLOSED_LOOP)
    rig.poll(0.05)
    st = axis.status()
    assert (st.armed, st.state, st.error_code, st.error_text) == (False, "CLOSED_LOOP_CONTROL", 0,
                                                                  "firmware not detected yet")
    assert st.info == "detecting the firmware"


def test_the_send_guard_refuses_version_dependent_frames_before_detection(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 1, firmware="auto")
    axis._send(encode_reboot(1, 1))  # what a bug would send: 0x016 "save" only reboots a 0.5 board
    assert rig.sent() == []
    assert axis.counters()["refused_before_detection"] == 1


# ------------------------------------------------------------------------ detection outcomes
def test_auto_detects_0_6_and_arms_only_on_a_heartbeat_one_period_after_the_request(rig: Rig) -> None:
    axis = OdriveAxis("left", rig.port, 1, firmware="auto")
    axis.request_enable(0.0)
    rig.sent()
    rig.heartbeat06(1, 0, CLOSED_LOOP, BUSY)  # 0.6.11 reports BUSY all through closed loop
    rig.version(1)
    rig.poll(0.01)
    assert axis.firmware == "0.6"
    assert axis.status().info == ("ODrive S1 (hardware 5.2.0), firmware 0.6.10 (detected: Get_Version reply and "
                                  "0.6 heartbeat layout)")
    assert cmds(rig.sent())[-1] == 0x07  # Set_Axis_State at 0.01, once detected
    assert not axis.status().armed  # that heartbeat may predate Set_Axis_State (no sequence number)
    rig.heartbeat06(1, 0, CLOSED_LOOP, BUSY)
    rig.poll(0.11)  # exactly one heartbeat period after Set_Axis_State: still not trusted
    assert not axis.status().armed
    rig.heartbeat06(1, 0, CLOSED_LOOP, BUSY)
    rig.poll(0.12)
    assert axis.status().armed  # BUSY is not waited on


def test_auto_detects_0_5_when_no_reply_comes_within_the_probe_timeout(rig: Rig) -> None:
    axis = OdriveAxis("left", rig.port, 1, firmware="auto")
    rig.heartbeat05(1, 0, IDLE)
    rig.poll(0.0)
    axis.request_enable(0.0)
    rig.sent()
    rig.heartbeat05(1, 0, CLOSED_LOOP)
    rig.poll(0.05)
    assert axis.firmware is None and not axis.status().armed
    rig.heartbeat05(1, 0, IDLE)
    rig.poll(0.1)  # the probe timed out: 0.5; the arming frames go out now
    assert axis.firmware == "0.5" and not axis.status().armed
    assert cmds(rig.sent()) == [0x0B, 0x18, 0x0D, 0x07]
    rig.heartbeat05(1, 0, CLOSED_LOOP)
    rig.poll(0.2)  # the first heartbeat after Set_Axis_State arms
    st = axis.status()
    assert st.armed and st.error_text == ""
    assert st.info == "ODrive firmware 0.5.x (detected: 0.5 heartbeat layout, no Get_Version reply within 0.10 s)"
    axis.clear_errors(0.2)
    assert rig.sent()[-1] == (0x038, b"", False)  # now the 0.5 form


def test_auto_node_0_with_a_0_5_heartbeat_never_sends_id_0x000(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 0, firmware="auto")
    rig.heartbeat05(0, 0, IDLE)
    rig.poll(0.0)
    axis.request_enable(0.0)
    for k in range(1, 60):
        rig.poll(k * 0.01)
    assert axis.firmware == "0.5"
    assert all(can_id != 0x000 for can_id, _, _ in rig.sent())


def test_auto_node_0_asked_to_arm_before_any_heartbeat_sends_nothing_until_its_0_5_layout_decides(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 0, firmware="auto")
    axis.request_enable(0.0)
    rig.poll(0.05)
    assert rig.sent() == [(0x00D, ZERO_SPEED, False)]  # zero speed; no probe (node 0 listens first), no arming
    rig.heartbeat05(0, 0, IDLE)
    rig.poll(0.06)
    assert axis.firmware == "0.5"
    assert cmds(rig.sent()) == [0x0B, 0x18, 0x0D, 0x07]  # the arming sequence, only now


def test_auto_node_0_on_0_6_is_probed_after_listening_and_configured_only_after_its_reply(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 0, firmware="auto", wheel_speed_limit_rad_s=20.0)
    axis.request_enable(0.0)
    for k in range(1, 50):
        rig.heartbeat06(0, 0, IDLE)
        rig.poll(k * 0.01)
        axis.set_wheel_speed(0.0, k * 0.01)  # the loop's zero: held back while the arming waits
    assert rig.sent() == [(0x00D, ZERO_SPEED, False)]  # listening for CANopen traffic: not even the probe on 0x000
    rig.poll(0.5)
    assert rig.sent() == [(0x000, b"", True)]
    rig.version(0)
    rig.poll(0.51)
    assert axis.firmware == "0.6"
    assert cmds(rig.sent()) == [0x0B, 0x18, 0x0D, 0x0F, 0x07]


def test_auto_node_0_on_a_canopen_bus_never_probes_and_fails_naming_the_traffic(rig: Rig) -> None:
    axis = OdriveAxis("right", rig.port, 0, firmware="auto")
    rig.raw(0x705, b"\x05")  # a CANopen node 5 heartbeat (operational)
    rig.heartbeat06(0, 0, IDLE)
    rig.poll(0.0)
    axis.request_enable(0.0)
    for k in range(1, 100):
        rig.heartbeat06(0, 0, CLOSED_LOOP)
        rig.poll(k * 0.01)
    frames = rig.sent()
    assert all(can_id != 0x000 for can_id, _, _ in frames)
    st = axis.status()
    assert st.error_code == ERROR_FIRMWARE_UNKNOWN and not st.armed
    assert "CANopen traffic (heartbeat of CANopen node 5 on 0x705)" in st.error_text
    assert 'set drives.right.firmware to "0.5" or "0.6" by hand' in st.error_text


def test_a_detection_failure_idles_the_axis_and_names_what_was_seen(rig: Rig) -> None:
    axis = OdriveAxis("left", rig.port, 1, firmware="auto")
    axis.request_enable(0.0)
    rig.sent()
    rig.heartbeat06(1, 0, CLOSED_LOOP)  # looks like 0.6, but nobody answers Get_Version
    rig.poll(0.05)
    for t_s in (0.25, 0.5, 0.75):
        rig.poll(t_s)
        assert rig.sent() == [(0x020, b"", True)]  # asked again
    rig.poll(1.0)
    st = axis.status()
    assert (st.armed, st.error_code) == (False, ERROR_FIRMWARE_UNKNOWN)
    assert "heartbeat looks like firmware 0.6 (bytes 5-7 = 00 01 00)" in st.error_text
    assert "no Get_Version reply came within 1.00 s" in st.error_text
    assert rig.sent() == [(0x02D, struct.pack("<ff", 0.0, 0.0), False), (0x027, struct.pack("<I4x", IDLE), False)]


def test_a_late_version_reply_disarms_an_axis_taken_for_0_5(rig: Rig) -> None:
    axis = OdriveAxis("left", rig.port, 1, firmware="auto")
    axis.request_enable(0.0)
    rig.heartbeat05(1, 0, IDLE)
    rig.poll(0.1)
    rig.heartbeat05(1, 0, CLOSED_LOOP)
    rig.poll(0.2)
    assert axis.firmware == "0.5" and axis.status().armed
    rig.sent()
    rig.version(1)  # a 0.6 answer held up beyond the probe timeout: the heartbeat layout was wrong
    rig.poll(0.3)
    st = axis.status()
    assert (st.armed, st.error_code) == (False, ERROR_FIRMWARE_UNKNOWN)
    assert "after it was taken for 0.5" in st.error_text
    assert rig.sent() == [(0x02D, struct.pack("<ff", 0.0, 0.0), False), (0x027, struct.pack("<I4x", IDLE), False)]


def test_a_0_5_heartbeat_with_a_version_reply_is_refused(rig: Rig) -> None:
    axis = OdriveAxis("left", rig.port, 1, firmware="auto")
    axis.request_enable(0.0)
    rig.heartbeat05(1, 0, IDLE)
    rig.version(1)
    rig.poll(0.01)
    st = axis.status()
    assert st.error_code == ERROR_FIRMWARE_UNKNOWN and "looks like firmware 0.5" in st.error_text


def test_firmware_set_by_hand_skips_detection(rig: Rig) -> None:
    axis = OdriveAxis("left", rig.port, 1, firmware="0.6")
    axis.request_enable(0.0)
    frames = rig.sent()
    assert frames[1] == (0x038, b"\x00", False)
    assert frames[-1] == (0x020, b"", True)  # the version is read for the status, not to decide
    rig.heartbeat06(1, 0, CLOSED_LOOP)
    rig.poll(0.15)
    assert axis.firmware == "0.6" and axis.status().armed


# ------------------------------------------------------------------------ 0.6 errors
@pytest.fixture
def armed06(rig: Rig) -> OdriveAxis:
    axis = OdriveAxis("left", rig.port, 1, firmware="0.6")
    axis.request_enable(0.0)
    rig.version(1)
    rig.heartbeat06(1, 0, CLOSED_LOOP)
    rig.poll(0.2)
    rig.sent()
    assert axis.status().armed
    return axis


def test_a_0_6_error_disarms_names_its_bits_and_asks_once_for_get_error(rig: Rig, armed06: OdriveAxis) -> None:
    rig.heartbeat06(1, DRV_FAULT, IDLE, DISARMED)
    rig.poll(1.0)
    st = armed06.status()
    assert (st.armed, st.error_code, st.error_text) == (False, DRV_FAULT, "DRV_FAULT, procedure result DISARMED")
    assert rig.sent() == [(0x023, b"", True)]  # Get_Error request on 1 << 5 | 0x03
    rig.heartbeat06(1, DRV_FAULT, IDLE, DISARMED)
    rig.raw(0x023, struct.pack("<II", 0, DRV_FAULT))  # no longer active; latched as the disarm reason
    rig.poll(1.1)
    assert rig.sent() == []  # asked once per set of bits
    assert armed06.status().error_text == ("DRV_FAULT, procedure result DISARMED (active: none; disarm reason: "
                                           "DRV_FAULT)")


def test_the_0_6_watchdog_and_estop_bits_are_named(rig: Rig, armed06: OdriveAxis) -> None:
    rig.heartbeat06(1, WATCHDOG | 0x0200_0000, IDLE, DISARMED)
    rig.poll(1.0)
    assert armed06.status().error_text.startswith("WATCHDOG_TIMER_EXPIRED|ESTOP_REQUESTED")


def test_re_arming_0_6_sends_the_one_byte_clear_errors(rig: Rig, armed06: OdriveAxis) -> None:
    rig.heartbeat06(1, DRV_FAULT, IDLE, DISARMED)
    rig.poll(1.0)
    rig.sent()
    armed06.request_enable(1.1)
    assert (0x038, b"\x00", False) in rig.sent()
    rig.heartbeat06(1, 0, CLOSED_LOOP)
    rig.poll(1.15)
    assert not armed06.status().armed  # within one heartbeat period of the new request
    rig.heartbeat06(1, 0, CLOSED_LOOP)
    rig.poll(1.25)
    assert armed06.status().armed and armed06.status().error_text == ""


# ------------------------------------------------------------------------ 0.6 watchdog over RxSdo
def flat_endpoints(tmp_path: Path, fw: str = "0.6.10", hw: str = "5.2.0", **override: object) -> Path:
    doc = {"fw_version": fw, "hw_version": hw, "endpoints": {
        "axis0.config.watchdog_timeout": {"id": 0x101, "type": "float"},
        "axis0.config.enable_watchdog": {"id": 0x102, "type": "bool"},
        **override}}
    path = tmp_path / "flat_endpoints.json"
    path.write_text(json.dumps(doc))
    return path


def watchdog_axis(rig: Rig, tmp_path: Path, **kwargs: object) -> OdriveAxis:
    path = kwargs.pop("path", None) or flat_endpoints(tmp_path)
    axis = OdriveAxis("left", rig.port, 1, firmware="0.6", watchdog_timeout_s=0.2, flat_endpoints=path)
    axis.request_enable(0.0)
    rig.sent()
    rig.heartbeat06(1, 0, CLOSED_LOOP)
    rig.version(1)
    rig.poll(0.01)
    return axis


def test_the_watchdog_is_written_then_read_back_after_settling_and_only_then_arms(rig: Rig, tmp_path: Path) -> None:
    axis = watchdog_axis(rig, tmp_path)
    assert rig.sent() == [
        (0x024, bytes([1, 0x01, 0x01, 0]) + struct.pack("<f", 0.2), False),  # write watchdog_timeout 0.2 s
        (0x024, bytes([1, 0x02, 0x01, 0, 1]), False),  # write enable_watchdog true
    ]
    rig.raw(0x025, bytes([0, 0x01, 0x01, 0]))  # a 0.6.11 write confirmation without value: not an answer
    rig.poll(0.05)
    assert rig.sent() == []  # still settling
    rig.poll(0.11)
    assert rig.sent() == [(0x024, bytes([0, 0x01, 0x01, 0]), False), (0x024, bytes([0, 0x02, 0x01, 0]), False)]
    rig.heartbeat06(1, 0, CLOSED_LOOP)
    rig.poll(0.15)
    assert not axis.status().armed  # trusted heartbeat, but the watchdog is not confirmed yet
    rig.raw(0x025, bytes([0, 0x01, 0x01, 0]) + struct.pack("<f", 0.2))
    rig.raw(0x025, bytes([0, 0x02, 0x01, 0, 1]))
    rig.poll(0.16)
    st = axis.status()
    assert st.armed and st.info.endswith(", CAN watchdog 0.2 s")


def test_a_flat_endpoints_file_of_another_build_is_refused(rig: Rig, tmp_path: Path) -> None:
    axis = watchdog_axis(rig, tmp_path, path=flat_endpoints(tmp_path, fw="0.6.9"))
    st = axis.status()
    assert st.error_code == ERROR_WATCHDOG_SETUP
    assert "is for firmware 0.6.9 on hardware 5.2.0, but the drive reports firmware 0.6.10" in st.error_text
    assert all(can_id & 0x1F != 0x04 for can_id, _, _ in rig.sent())  # no endpoint written


def test_a_watchdog_that_does_not_read_back_fails(rig: Rig, tmp_path: Path) -> None:
    axis = watchdog_axis(rig, tmp_path)
    rig.poll(0.11)
    rig.raw(0x025, bytes([0, 0x02, 0x01, 0, 0]))  # enable_watchdog reads false
    rig.poll(0.12)
    st = axis.status()
    assert st.error_code == ERROR_WATCHDOG_SETUP and not st.armed
    assert "axis0.config.enable_watchdog (endpoint 258) reads back 00 after writing 01" in st.error_text


def test_a_watchdog_read_without_answer_fails_after_the_reply_timeout(rig: Rig, tmp_path: Path) -> None:
    axis = watchdog_axis(rig, tmp_path)
    rig.poll(0.11)
    rig.poll(0.6)
    assert axis.status().error_code == 0  # 0.49 s after the reads: not yet
    rig.poll(0.62)
    st = axis.status()
    assert st.error_code == ERROR_WATCHDOG_SETUP and "no TxSdo answer within 0.50 s" in st.error_text


def test_watchdog_settings_are_checked_at_construction(rig: Rig, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"needs firmware 0\.6"):
        OdriveAxis("left", rig.port, 1, firmware="0.5", watchdog_timeout_s=0.2, flat_endpoints=flat_endpoints(tmp_path))
    with pytest.raises(ValueError, match="needs flat_endpoints"):
        OdriveAxis("left", rig.port, 2, firmware="0.6", watchdog_timeout_s=0.2)
    with pytest.raises(ValueError, match="cannot read"):
        OdriveAxis("left", rig.port, 3, firmware="0.6", watchdog_timeout_s=0.2, flat_endpoints=tmp_path / "none.json")
    bad = flat_endpoints(tmp_path, **{"axis0.config.enable_watchdog": {"id": 9, "type": "float"}})
    with pytest.raises(ValueError, match="enable_watchdog' is float id 9, expected bool"):
        OdriveAxis("left", rig.port, 4, firmware="0.6", watchdog_timeout_s=0.2, flat_endpoints=bad)


def test_set_limits_converts_the_wheel_limit_to_motor_turns_whatever_the_direction(rig: Rig) -> None:
    axis = OdriveAxis("left", rig.port, 1, gear_ratio=10.0, direction=-1, wheel_speed_limit_rad_s=2 * math.pi,
                      current_limit_a=25.0)
    axis.request_enable(0.0)
    limits = [data for can_id, data, _ in rig.sent() if can_id == 0x02F]
    assert limits == [struct.pack("<ff", 10.0, 25.0)]  # 1 wheel rev/s * 10 = 10 motor rev/s, not -10


def test_no_version_dependent_command_counts_as_same_meaning() -> None:
    assert CMD_GET_VERSION in SAME_MEANING_CMDS  # harmless on 0.5 (ignored), never on node 0 of a CANopen bus
    # Get_Error/Get_Motor_Error, RxSdo/Get_Encoder_Error, Address/Set_Axis_Node_ID, Reboot, float turns/int32
    # counts, Get_Torques/Get_ADC_Voltage, Get_Powers/Get_Controller_Error, Get_Temperature/sensorless estimates
    assert {0x03, 0x04, 0x05, 0x06, 0x15, 0x16, 0x19, 0x1C, 0x1D}.isdisjoint(SAME_MEANING_CMDS)
