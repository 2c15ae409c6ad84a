"""The full stack in lock-step on emulated ODrive 0.6 axes (and 0.5 ones, and a mixed pair).

Daemon loop, OdriveAxis with firmware "auto" (the default) or set by hand, real CAN frames on a
virtual bus, sim_bus's 0.6 emulator and the plant. Error bits and their names below are written
from the 0.6.10 DBC's value table (docs/drives.md §2), not taken from the code.
"""

from __future__ import annotations

import json
import struct
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from sim_bus.odrive.endpoints06 import flat_endpoints_document
from tests.integration.test_lockstep_stack import DIAGONAL, IDEAL, WIDE_LIMITS, config, run_rows, steady, steady_max_abs
from wmr_drive.cli.app import simulate
from wmr_drive.core.state_machine import EStop, Reset

V06 = "sim.odrive_firmware='0.6'"
ODRIVE_ERRORS = [
    (0x00000001, "INITIALIZING"), (0x00000002, "SYSTEM_LEVEL"), (0x00000004, "TIMING_ERROR"),
    (0x00000008, "MISSING_ESTIMATE"), (0x00000010, "BAD_CONFIG"), (0x00000020, "DRV_FAULT"),
    (0x00000040, "MISSING_INPUT"), (0x00000100, "DC_BUS_OVER_VOLTAGE"), (0x00000200, "DC_BUS_UNDER_VOLTAGE"),
    (0x00000400, "DC_BUS_OVER_CURRENT"), (0x00000800, "DC_BUS_OVER_REGEN_CURRENT"),
    (0x00001000, "CURRENT_LIMIT_VIOLATION"), (0x00002000, "MOTOR_OVER_TEMP"), (0x00004000, "INVERTER_OVER_TEMP"),
    (0x00008000, "VELOCITY_LIMIT_VIOLATION"), (0x00010000, "POSITION_LIMIT_VIOLATION"),
    (0x01000000, "WATCHDOG_TIMER_EXPIRED"), (0x02000000, "ESTOP_REQUESTED"), (0x04000000, "SPINOUT_DETECTED"),
    (0x08000000, "BRAKE_RESISTOR_DISARMED"), (0x10000000, "THERMISTOR_DISCONNECTED"),
    (0x40000000, "CALIBRATION_ERROR"),
]
# Host -> drive command ids that mean the same on 0.5 and 0.6 (doc §7), Get_Version (ignored by 0.5), Estop.
SAME_MEANING = {0x00, 0x02, 0x07, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F, 0x11, 0x12, 0x13, 0x18, 0x1A, 0x1B}


class BusRecorder:
    """A third node on the lock-step channel: every frame the daemon sends, tagged with its cycle time."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.frames: list[tuple[float, can.Message]] = []
        self.detected: dict[str, float] = {}

    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        while (msg := self.bus.recv(0)) is not None:
            self.frames.append((t_s, msg))
        for name in ("right", "left"):
            drive = getattr(core, name)
            if name not in self.detected and drive.firmware is not None:
                self.detected[name] = t_s

    def host_frames(self, node: int) -> list[tuple[float, can.Message]]:
        # Device -> host ids (heartbeat, estimates, replies) come from the emulator: not the daemon's.
        return [(t, m) for t, m in self.frames if m.arbitration_id >> 5 == node
                and m.arbitration_id & 0x1F not in (0x01, 0x05, 0x09) and not (
                    m.arbitration_id & 0x1F in (0x00, 0x03) and len(m.data) == 8)]


@pytest.fixture
def recorder() -> Iterator[tuple[str, BusRecorder]]:
    channel = f"wmr-test-06-{uuid.uuid4().hex}"
    rec = BusRecorder(channel)
    yield channel, rec
    rec.bus.shutdown()


def endpoints_file(tmp_path: Path, product: str = "s1", fw: tuple[int, int, int] = (0, 6, 10)) -> str:
    path = tmp_path / f"flat_endpoints-{product}-{'.'.join(map(str, fw))}.json"
    path.write_text(json.dumps(flat_endpoints_document(product, fw)))
    return str(path)


# ------------------------------------------------------------------------ arming and tracking
def test_0_6_axes_arm_and_report_what_they_are(recorder: tuple[str, BusRecorder]) -> None:
    channel, rec = recorder
    summary = simulate(config(V06, *IDEAL), DIAGONAL, 1.5, on_cycle=rec, channel=channel)
    assert summary["state"] == "TRACKING" and summary["fault"] is None
    # Node 1 answers the probe at once; node 0 is probed only after 0.5 s without CANopen traffic.
    assert rec.detected["left"] == pytest.approx(0.01)
    assert 0.5 <= rec.detected["right"] <= 0.52


def test_status_shows_version_and_hardware_of_each_drive() -> None:
    infos: dict[str, str] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - 1.0) < 1e-9:
            infos.update({k: v["info"] for k, v in core.status().drives.items()})

    simulate(config(V06, "sim.odrive_product=micro", "sim.odrive_fw_version=[0,6,11]", *IDEAL), DIAGONAL, 1.0,
             on_cycle=on_cycle)
    assert infos["right"].startswith("ODrive Micro (hardware 6.1.0), firmware 0.6.11 (detected")
    assert infos["left"].startswith("ODrive Micro (hardware 6.1.0), firmware 0.6.11 (detected")


@pytest.mark.parametrize("firmware", ["0.5", "0.6"])
def test_the_diagonal_is_tracked_within_the_same_figures_on_both_firmwares(firmware: str, tmp_path: Path) -> None:
    # position_orientation lags along track by v / Kp = 0.1 / 20 = 5.0 mm (docs/controllers.md §8), within 3 %.
    cfg = config(f"sim.odrive_firmware='{firmware}'", "control.controller=position_orientation",
                 "sim.start_pose=[0, 0, 0.7853981633974483]", *IDEAL, *WIDE_LIMITS)
    summary, rows = run_rows(cfg, 40.0, tmp_path)
    assert summary["fault"] is None
    assert steady(rows, "along_track_m") == pytest.approx(0.005, rel=0.03)
    assert steady_max_abs(rows, "cross_track_m") < 0.001


def test_kanayama_from_an_unaligned_start_holds_under_1_mm_on_0_6(tmp_path: Path) -> None:
    _, rows = run_rows(config(V06, "control.controller=kanayama", *IDEAL), 40.0, tmp_path)
    assert steady_max_abs(rows, "along_track_m") < 0.001
    assert steady_max_abs(rows, "cross_track_m") < 0.001


# ------------------------------------------------------------------------ errors, watchdog, e-stop
@pytest.mark.parametrize(("bit", "name"), ODRIVE_ERRORS, ids=[n for _, n in ODRIVE_ERRORS])
def test_each_0_6_error_bit_ends_in_fault_naming_it(bit: int, name: str) -> None:
    seen: dict[str, Any] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - 0.8) < 1e-9:
            seen["before"] = core.state
            robot.axes["left"].raise_error(bit)
        if "t_fault" not in seen and core.state == "FAULT":
            seen["t_fault"] = t_s

    summary = simulate(config(V06, *IDEAL), DIAGONAL, 1.0, on_cycle=on_cycle)
    assert seen["before"] == "TRACKING"
    assert summary["state"] == "FAULT"
    assert f"left drive: error 0x{bit:08X} ({name}" in summary["fault"]
    assert seen["t_fault"] - 0.8 <= 0.111  # the next heartbeat (100 ms) plus one cycle


def test_the_drive_watchdog_enabled_over_rx_sdo_expires_when_the_axis_hears_nothing(tmp_path: Path) -> None:
    def deafen(t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - 1.5) < 1e-9:
            robot.faults.set("deaf", "left")

    path = endpoints_file(tmp_path)
    # The emulated drive starts with its watchdog disabled: only the daemon's RxSdo writes enable it.
    base = [V06, "sim.watchdog_timeout_s=0", *IDEAL]
    summary = simulate(config(*base, "drives.left.watchdog_timeout_s=0.1", f"drives.left.flat_endpoints={path}"),
                       DIAGONAL, 2.0, on_cycle=deafen)
    assert summary["state"] == "FAULT"
    assert "left drive: error 0x01000000 (WATCHDOG_TIMER_EXPIRED" in summary["fault"]
    # Without the setting the same deafness trips nothing on the drive (the daemon cannot tell).
    summary = simulate(config(*base), DIAGONAL, 2.0, on_cycle=deafen)
    assert summary["state"] == "TRACKING"


def test_estop_command_holds_both_0_6_axes_idle_until_reset() -> None:
    seen: dict[str, Any] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if abs(t_s - 1.0) < 1e-9:
            seen["estop"] = core.submit(EStop())
        if abs(t_s - 1.02) < 1e-9:
            seen["axes"] = {w: (a.armed, a.vel_setpoint_rev_s) for w, a in robot.axes.items()}
        if abs(t_s - 2.0) < 1e-9:
            seen["reset"] = core.submit(Reset())

    summary = simulate(config(V06, *IDEAL), DIAGONAL, 2.5, on_cycle=on_cycle)
    assert seen["estop"].result(timeout=0)["state"] == "ESTOP"
    assert seen["axes"] == {"right": (False, 0.0), "left": (False, 0.0)}
    assert seen["reset"].result(timeout=0)["ok"] is True
    assert summary["state"] == "IDLE"


def test_an_estop_frame_from_another_node_faults_naming_estop_requested(recorder: tuple[str, BusRecorder]) -> None:
    channel, rec = recorder

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        rec(t_s, core, robot)
        if abs(t_s - 1.0) < 1e-9:
            rec.bus.send(can.Message(arbitration_id=1 << 5 | 0x02, data=b"", is_extended_id=False))

    summary = simulate(config(V06, *IDEAL), DIAGONAL, 1.3, on_cycle=on_cycle, channel=channel)
    assert summary["state"] == "FAULT"
    assert "left drive: error 0x02000000 (ESTOP_REQUESTED" in summary["fault"]


# ------------------------------------------------------------------------ detection
@pytest.mark.parametrize(("sim_firmware", "expected"), [
    ("0.5", "ODrive firmware 0.5.x (detected"), ("0.6", "ODrive S1 (hardware 5.2.0), firmware 0.6.10 (detected")])
def test_auto_detects_each_firmware(sim_firmware: str, expected: str) -> None:
    infos: dict[str, str] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        infos.update({k: v["info"] for k, v in core.status().drives.items()})

    summary = simulate(config(f"sim.odrive_firmware='{sim_firmware}'", *IDEAL), DIAGONAL, 1.0, on_cycle=on_cycle)
    assert summary["state"] == "TRACKING"
    assert infos["right"].startswith(expected) and infos["left"].startswith(expected)


def test_a_mixed_pair_is_handled_each_axis_with_its_own_firmware() -> None:
    infos: dict[str, str] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        infos.update({k: v["info"] for k, v in core.status().drives.items()})

    mixed = config("sim.odrive_firmware={right: '0.5', left: '0.6'}", "control.controller=kanayama", *IDEAL)
    summary = simulate(mixed, DIAGONAL, 5.0, on_cycle=on_cycle)
    assert summary["state"] == "TRACKING" and summary["fault"] is None
    assert infos["right"].startswith("ODrive firmware 0.5.x (detected")
    assert infos["left"].startswith("ODrive S1 (hardware 5.2.0), firmware 0.6.10 (detected")
    assert abs(summary["cross_track_m"]) < 0.01


@pytest.mark.parametrize("sim_firmware", ["0.5", "0.6", "mixed"])
def test_no_version_dependent_frame_is_sent_before_detection_completes(
    sim_firmware: str, recorder: tuple[str, BusRecorder], tmp_path: Path
) -> None:
    channel, rec = recorder
    chosen = "{right: '0.6', left: '0.5'}" if sim_firmware == "mixed" else f"'{sim_firmware}'"
    path = endpoints_file(tmp_path)
    cfg = config(f"sim.odrive_firmware={chosen}", "drives.right.watchdog_timeout_s=0.2",
                 f"drives.right.flat_endpoints={path}", *IDEAL) if sim_firmware != "0.5" else config(
        f"sim.odrive_firmware={chosen}", *IDEAL)
    simulate(cfg, DIAGONAL, 1.5, on_cycle=rec, channel=channel)
    for name, node in (("right", 0), ("left", 1)):
        assert name in rec.detected
        before = [m for t, m in rec.host_frames(node) if t < rec.detected[name]]
        # Node 0 with a 0.5 heartbeat is decided in the arming cycle itself (no probe); every other
        # case waits for the probe's answer or timeout, with the arming frames already out.
        assert bool(before) == (rec.detected[name] > 0.0)
        for m in before:
            assert m.arbitration_id & 0x1F in SAME_MEANING, f"{name}: 0x{m.arbitration_id:03X} before detection"
            if m.arbitration_id & 0x1F == 0x18:
                assert bytes(m.data) == b"\x00"  # Clear_Errors in the form both read alike
        later = {m.arbitration_id & 0x1F for t, m in rec.host_frames(node) if t > rec.detected[name]}
        if sim_firmware != "0.5" and name == "right":
            assert 0x04 in later  # RxSdo (the watchdog set-up) only once 0.6 is known
    # Node 0's Get_Version id is 0x000 (CANopen NMT): only sent when its heartbeat looks like 0.6.
    node0_probes = [m for _, m in rec.host_frames(0) if m.arbitration_id == 0x000]
    assert bool(node0_probes) == (sim_firmware != "0.5")


def test_node_0_is_never_probed_on_a_bus_with_canopen_traffic(recorder: tuple[str, BusRecorder]) -> None:
    channel, rec = recorder

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        if round(t_s * 100) % 10 == 0:  # a CANopen node 5 heartbeat (operational) every 100 ms
            rec.bus.send(can.Message(arbitration_id=0x705, data=b"\x05", is_extended_id=False))
        rec(t_s, core, robot)

    summary = simulate(config(V06, "safety.arm_timeout_s=1.0", *IDEAL), DIAGONAL, 1.5, on_cycle=on_cycle,
                       channel=channel)
    assert not [m for _, m in rec.frames if m.arbitration_id == 0x000 and not m.data]
    failure = summary["startup_failure"]
    assert failure is not None and "right drive: error 0x100000000 (firmware detection failed" in failure
    assert "CANopen traffic (heartbeat of CANopen node 5 on 0x705)" in failure
    assert 'set drives.right.firmware to "0.5" or "0.6" by hand' in failure
    # Set by hand, it arms on the same bus (its version stays unread: node 0 is not probed there).
    summary = simulate(config(V06, "drives.right.firmware='0.6'", *IDEAL), DIAGONAL, 1.5, on_cycle=on_cycle,
                       channel=channel)
    assert summary["state"] == "TRACKING"


def test_a_0_6_drive_that_does_not_answer_get_version_fails_start_up_saying_how_to_set_firmware() -> None:
    old = [V06, "sim.odrive_fw_version=[0,6,8]", "safety.arm_timeout_s=1.6", *IDEAL]
    summary = simulate(config(*old), DIAGONAL, 2.0)
    failure = summary["startup_failure"]
    assert failure is not None
    assert "heartbeat looks like firmware 0.6" in failure and "no Get_Version reply came within 1.00 s" in failure
    assert "set drives." in failure and '.firmware to "0.5" or "0.6" by hand' in failure
    summary = simulate(config(*old, "drives.right.firmware='0.6'", "drives.left.firmware='0.6'"), DIAGONAL, 1.5)
    assert summary["state"] == "TRACKING"


def test_a_flat_endpoints_file_of_another_build_fails_start_up_naming_both_versions(tmp_path: Path) -> None:
    path = endpoints_file(tmp_path, fw=(0, 6, 9))
    summary = simulate(config(V06, "drives.left.watchdog_timeout_s=0.2", f"drives.left.flat_endpoints={path}",
                              "safety.arm_timeout_s=1.0", *IDEAL), DIAGONAL, 1.5)
    failure = summary["startup_failure"]
    assert failure is not None and "left drive: error 0x200000000 (watchdog set-up failed" in failure
    assert "is for firmware 0.6.9 on hardware 5.2.0, but the drive reports firmware 0.6.10" in failure


def test_the_limits_reach_the_0_6_drive_as_motor_turns() -> None:
    seen: dict[str, float] = {}

    def on_cycle(t_s: float, core: Any, robot: Any) -> None:
        seen.update({w: a.vel_limit_rev_s for w, a in robot.axes.items()})

    # 1 s: node 0 is configured only once detected, after listening 0.5 s for CANopen traffic
    simulate(config(V06, "limits.wheel_speed_rad_s=12.5", *IDEAL), DIAGONAL, 1.0, on_cycle=on_cycle)
    expected = struct.unpack("<f", struct.pack("<f", 12.5 / (2 * 3.141592653589793)))[0]  # gear 1, float32
    assert seen == {"right": expected, "left": expected}
