"""Firmware detection (drivers.odrive.detect): heartbeat layouts and the Get_Version cross-check, pure."""

from __future__ import annotations

import pytest

from drivers.odrive.bus_watch import canopen_frame
from drivers.odrive.codec06 import VersionInfo
from drivers.odrive.detect import FirmwareDetector, heartbeat_layout

IDLE_05 = bytes.fromhex("0000000001000080")  # 0.5.6 at idle: trajectory_done (bit 63) set
IDLE_06 = bytes.fromhex("0000000001000100")  # 0.6.11 Micro capture at idle
S1_0610 = VersionInfo(2, 5, 2, 0, 0, 6, 10, 0)


@pytest.mark.parametrize(
    ("payload", "layout"),
    [
        (IDLE_05, "0.5"),
        (bytes.fromhex("4000000008010181"), "0.5"),  # MOTOR_FAILED, closed loop, every 0.5 flag set
        (IDLE_06, "0.6"),
        (bytes.fromhex("0000000108030100"), "0.6"),  # watchdog bit, closed loop, DISARMED
        (bytes.fromhex("0000000001100000"), "0.6"),  # procedure result 16, trajectory not done
        (bytes.fromhex("0000000008000000"), "0.6"),  # also what 0.5.2 (state as u32) sends: ambiguous
        (bytes.fromhex("0000000001000040"), "neither"),  # byte 7 with a bit 0.5 never sets
        (bytes.fromhex("0000000001110000"), "neither"),  # procedure result 17: none such
        (bytes.fromhex("0000000001000200"), "neither"),  # byte 6 = 2
        (bytes.fromhex("00000000010001"), "neither"),  # 7 bytes
    ],
)
def test_heartbeat_layout(payload: bytes, layout: str) -> None:
    assert heartbeat_layout(payload) == layout


def detector(node_id: int = 1, **kwargs: object) -> FirmwareDetector:
    d = FirmwareDetector(node_id, **kwargs)  # type: ignore[arg-type]
    d.start(0.0)
    return d


def test_a_0_6_heartbeat_and_a_version_reply_make_0_6() -> None:
    d = detector()
    assert d.step(0.0) is True  # probe at once (node != 0), even before a heartbeat
    assert d.step(0.0) is False  # once
    d.on_heartbeat(IDLE_06, 0.005)
    d.on_version(S1_0610, 0.01)
    d.step(0.01)
    assert (d.firmware, d.failure, d.done) == ("0.6", None, True)
    assert d.describe() == "ODrive S1 (hardware 5.2.0), firmware 0.6.10 (detected: Get_Version reply and 0.6 " \
                           "heartbeat layout)"


def test_a_0_5_heartbeat_and_no_reply_make_0_5_after_the_probe_timeout() -> None:
    d = detector(probe_timeout_s=0.1)
    d.on_heartbeat(IDLE_05, 0.0)
    assert d.step(0.0) is True
    d.step(0.099)
    assert d.firmware is None and not d.done
    d.step(0.1)  # exactly one timeout later (lock-step times are exact)
    assert (d.firmware, d.failure) == ("0.5", None)
    assert "no Get_Version reply within 0.10 s" in d.describe()


def test_a_0_6_heartbeat_without_a_reply_is_asked_again_then_fails_saying_what_was_seen() -> None:
    d = detector()
    d.on_heartbeat(IDLE_06, 0.0)
    probes = [k / 100 for k in range(0, 100) if d.step(k / 100)]
    assert probes == [0.0, 0.25, 0.5, 0.75]  # every 0.25 s: a reply may be held up on the way
    assert d.failure is None
    d.step(1.0)
    assert d.firmware is None
    assert d.failure is not None
    assert "looks like firmware 0.6 (bytes 5-7 = 00 01 00)" in d.failure
    assert "no Get_Version reply came within 1.00 s (4 requests" in d.failure


def test_a_late_reply_after_a_0_5_decision_is_a_disagreement() -> None:
    d = detector()
    d.on_heartbeat(IDLE_05, 0.0)
    d.step(0.0)
    d.step(0.1)
    assert d.firmware == "0.5"
    d.on_version(S1_0610, 0.3)  # held up on a congested link: it still counts
    assert d.firmware is None
    assert d.failure is not None and "after it was taken for 0.5" in d.failure


def test_a_0_5_heartbeat_with_a_version_reply_is_a_disagreement() -> None:
    d = detector()
    d.on_heartbeat(IDLE_05, 0.0)
    d.step(0.0)
    d.on_version(S1_0610, 0.01)
    d.step(0.01)
    assert d.failure is not None and "looks like firmware 0.5" in d.failure and "ODrive S1" in d.failure


def test_a_reply_with_another_firmware_line_is_refused() -> None:
    d = detector()
    d.on_heartbeat(IDLE_06, 0.0)
    d.step(0.0)
    d.on_version(VersionInfo(2, 5, 2, 0, 0, 7, 1, 0), 0.01)
    d.step(0.01)
    assert d.failure is not None and "firmware 0.7.1" in d.failure and "only 0.5.x and 0.6.x" in d.failure


def test_a_heartbeat_matching_neither_layout_fails_at_once() -> None:
    d = detector()
    d.on_heartbeat(bytes.fromhex("0000000001000040"), 0.0)
    d.step(0.0)
    assert d.failure is not None and "matches neither" in d.failure and "00 00 40" in d.failure


def test_without_any_heartbeat_nothing_is_decided() -> None:
    d = detector()
    d.step(0.0)
    d.step(5.0)
    assert (d.firmware, d.failure, d.done) == (None, None, False)
    assert d.describe() == "detecting the firmware"


def test_node_0_with_a_0_5_heartbeat_is_decided_without_a_probe() -> None:
    d = detector(node_id=0)
    d.on_heartbeat(IDLE_05, 0.0)
    assert d.step(0.0) is False  # id 0x000 is CANopen NMT: not sent
    assert d.firmware == "0.5"


def test_node_0_with_a_0_6_heartbeat_is_probed_only_after_listening_for_canopen() -> None:
    d = detector(node_id=0, canopen_listen_s=0.5)
    d.on_heartbeat(IDLE_06, 0.0)
    assert d.step(0.0) is False
    assert d.step(0.49) is False
    assert d.step(0.5) is True
    d.on_version(S1_0610, 0.51)
    d.step(0.51)
    assert d.firmware == "0.6"


def test_node_0_is_never_probed_on_a_bus_with_canopen_traffic() -> None:
    d = detector(node_id=0)
    d.on_heartbeat(IDLE_06, 0.0)
    seen = canopen_frame(0x705, b"\x05")
    assert seen == "heartbeat of CANopen node 5 on 0x705"
    for t in (0.0, 0.5, 1.0):
        assert d.step(t, seen) is False
    assert d.failure is not None and "CANopen traffic (heartbeat of CANopen node 5 on 0x705)" in d.failure


def test_firmware_0_6_set_by_hand_only_reads_the_version() -> None:
    d = detector(expected="0.6")
    assert d.firmware == "0.6" and not d.done  # the version is still to be read
    assert d.step(0.0) is True
    d.on_version(S1_0610, 0.01)
    assert d.done and d.describe().startswith("ODrive S1 (hardware 5.2.0), firmware 0.6.10 (configured)")


def test_firmware_0_6_set_by_hand_gives_up_on_the_version_after_the_timeout() -> None:
    d = detector(expected="0.6")
    d.step(0.0)
    d.step(0.9)
    assert not d.done
    d.step(1.0)
    assert d.done and d.firmware == "0.6" and d.version is None
    assert "no Get_Version reply" in d.describe()


def test_firmware_0_6_set_by_hand_on_node_0_of_a_canopen_bus_sends_no_probe() -> None:
    d = detector(node_id=0, expected="0.6")
    assert d.step(0.0, "NMT command 0x01 on 0x000") is False
    assert d.done and d.version is None and "CANopen" in d.describe()


def test_a_failed_detection_starts_afresh_on_the_next_start() -> None:
    d = detector()
    d.on_heartbeat(IDLE_06, 0.0)
    d.step(0.0)
    d.step(1.0)
    assert d.failure is not None
    d.start(2.0)
    assert d.failure is None and d.step(2.0) is True  # probes again
    d.on_version(S1_0610, 2.01)
    d.step(2.01)
    assert d.firmware == "0.6"


@pytest.mark.parametrize(
    ("can_id", "data", "seen"),
    [
        (0x000, b"\x01\x00", "NMT command 0x01 on 0x000"),
        (0x77F, b"\x7f", "heartbeat of CANopen node 127 on 0x77F"),
        (0x701, b"\x00", "heartbeat of CANopen node 1 on 0x701"),
        (0x000, b"", None),  # an empty frame on 0x000: ODrive node 0's Get_Version request
        (0x000, b"\x03\x00", None),  # no such NMT command
        (0x701, bytes(8), None),  # node 56's ODrive heartbeat (8 bytes)
        (0x705, b"\x01", None),  # no such NMT state
    ],
)
def test_canopen_frames(can_id: int, data: bytes, seen: str | None) -> None:
    assert canopen_frame(can_id, data) == seen
