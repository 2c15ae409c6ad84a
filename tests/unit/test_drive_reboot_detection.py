"""Each driver tells a drive that rebooted mid-run (brown-out, watchdog, a reset from another tool)
apart from motion and from its own disable, reports what showed it in `status().rebooted` until
the next request_enable, and keeps its wheel angle going instead of jumping with the restarted
position counter."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator

import pytest

from tests.unit.test_cia402_drive import HEARTBEAT
from tests.unit.test_cia402_drive import Rig as CiaRig
from tests.unit.test_odrive_axis import CLOSED_LOOP, IDLE, Rig, _armed_axis, _rig
from tests.unit.test_roboclaw_driver import FakeController, arm, cycle, make


@pytest.fixture
def odrive() -> Iterator[Rig]:
    r = _rig("test-reboot-odrive")
    yield r
    r.port.close()
    r.drive.shutdown()


# ------------------------------------------------------------------------ ODrive
def test_odrive_heartbeat_idle_with_no_error_while_armed_is_a_reboot(odrive: Rig) -> None:
    axis = _armed_axis(odrive)
    odrive.heartbeat(1, 0, IDLE)
    odrive.port.poll(0.02)
    st = axis.status()
    assert not st.armed and st.rebooted == "heartbeat IDLE with no error while armed"
    axis.request_enable(0.03)
    assert axis.status().rebooted == ""


def test_odrive_own_disable_or_an_error_is_not_a_reboot(odrive: Rig) -> None:
    axis = _armed_axis(odrive)
    axis.disable(0.02)
    odrive.heartbeat(1, 0, IDLE)
    odrive.port.poll(0.03)
    assert axis.status().rebooted == ""
    axis.request_enable(0.04)
    odrive.heartbeat(1, 0, CLOSED_LOOP)
    odrive.port.poll(0.05)
    odrive.heartbeat(1, 0x800, IDLE)  # watchdog expired: an error, not a reboot
    odrive.port.poll(0.06)
    assert axis.status().rebooted == "" and axis.status().error_code == 0x800


def test_odrive_pos_estimate_back_at_0_continues_the_angle_and_is_a_reboot(odrive: Rig) -> None:
    axis = _armed_axis(odrive)
    odrive.encoder(1, 50.0, 1.0)
    odrive.port.poll(0.02)
    odrive.encoder(1, 50.01, 1.0)
    odrive.port.poll(0.03)
    before = axis.feedback()
    assert before is not None
    odrive.encoder(1, 0.0, 1.0)  # rebooted: pos_estimate restarts, the wheel still turns
    odrive.port.poll(0.04)
    after = axis.feedback()
    assert after is not None and after.angle_rad == pytest.approx(before.angle_rad)
    assert axis.status().rebooted == "pos_estimate restarted at 0" and not axis.status().armed
    odrive.encoder(1, 0.01, 1.0)
    odrive.port.poll(0.05)
    later = axis.feedback()
    assert later is not None and later.angle_rad - after.angle_rad == pytest.approx(0.01 * 2 * math.pi, rel=1e-5)


def test_odrive_fast_motion_through_0_is_not_a_reboot(odrive: Rig) -> None:
    axis = _armed_axis(odrive)
    odrive.encoder(1, 0.5, -40.0)
    odrive.port.poll(0.02)
    odrive.encoder(1, 0.1, -40.0)  # 0.4 rev in 10 ms at 40 rev/s: motion
    odrive.port.poll(0.03)
    assert axis.status().rebooted == "" and axis.status().armed


# ------------------------------------------------------------------------ CiA 402
@pytest.fixture
def cia() -> Iterator[CiaRig]:
    r = CiaRig()
    yield r
    r.close()


def test_cia402_boot_up_frame_is_a_reboot_and_the_position_goes_on_without_a_jump(cia: CiaRig) -> None:
    cia.enable()
    cia.tpdo_feedback(123_456, 0)
    cia.cycle()
    before = cia.drive.feedback()
    assert before is not None
    cia.send(HEARTBEAT, b"\x00")  # boot-up
    cia.cycle()
    st = cia.drive.status()
    assert st.rebooted == "boot-up frame" and not st.armed and not cia.drive.bring_up_done
    cia.bring_up()  # the reset's request_enable: full bring-up from the first step
    assert cia.drive.status().rebooted == ""
    cia.tpdo_feedback(10, 0)  # 0x6064 restarted near 0
    cia.cycle()
    after = cia.drive.feedback()
    assert after is not None and after.angle_rad == pytest.approx(before.angle_rad)


def test_cia402_heartbeat_pre_operational_after_operational_is_a_reboot(cia: CiaRig) -> None:
    cia.enable()
    cia.send(HEARTBEAT, b"\x05")
    cia.cycle()
    cia.send(HEARTBEAT, b"\x7f")  # PRE-OPERATIONAL: its boot-up frame was missed (or someone reset it)
    cia.cycle()
    assert cia.drive.status().rebooted == "heartbeat PRE-OPERATIONAL after OPERATIONAL"


# ------------------------------------------------------------------------ RoboClaw
def test_roboclaw_counts_restarting_at_0_are_a_reboot_and_the_angle_goes_on() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left)
    ctl.counts = {16: 50_000, 17: 60_000}
    ctl.speeds = (600, -600)
    cycle(port, (right, left), 0.02, (1.0, -1.0))
    cycle(port, (right, left), 0.03, (1.0, -1.0))
    before = right.feedback()
    assert before is not None and right.status().armed
    ctl.counts = {16: 6, 17: struct.unpack(">I", struct.pack(">i", -6))[0]}  # reset: both count from 0
    cycle(port, (right, left), 0.04, (1.0, -1.0))
    cycle(port, (right, left), 0.05, (1.0, -1.0))
    st = right.status()
    assert st.rebooted == "encoder counts restarted at 0" and not st.armed
    assert left.status().rebooted == "encoder counts restarted at 0"  # one controller: both channels
    after = right.feedback()
    assert after is not None and abs(after.angle_rad - before.angle_rad) < 0.01
    right.request_enable(0.06)
    left.request_enable(0.06)
    cycle(port, (right, left), 0.06, (0.0, 0.0))
    assert right.status().rebooted == ""


def test_roboclaw_slow_motion_through_0_is_not_a_reboot() -> None:
    ctl = FakeController()
    port, right, left = make(ctl)
    arm(port, right, left)
    for k, counts in enumerate((300, 150, 0, -150)):
        ctl.counts = {16: counts & 0xFFFFFFFF, 17: 0}
        ctl.speeds = (-15_000, 0)
        cycle(port, (right, left), 0.02 + 0.01 * k, (0.0, 0.0))
    assert right.status().rebooted == ""
